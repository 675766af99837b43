"""What a loaded file holds, as a JSON-able dict (``retarget info --json``) and as tidy text."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from mocap.io.mot import CoordinateTable
from mocap.markers import Trajectories
from mocap.motion import Motion
from mocap.sample_validity import detect_invalid_samples
from mocap.units import up_option

__all__ = ["format_summary", "gap_runs", "summarize"]


def gap_runs(missing: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Gaps of each marker: ``(count (M,), longest (M,))`` in frames, from ``missing (F, M)`` bool."""
    miss = np.asarray(missing, dtype=bool)
    F, M = miss.shape
    padded = np.zeros((F + 2, M), dtype=np.int8)
    padded[1:-1] = miss
    d = np.diff(padded, axis=0)  # +1 where a gap starts, -1 one past where it ends
    count = (d == 1).sum(axis=0)
    longest = np.zeros(M, dtype=np.int64)
    for m in np.flatnonzero(count):
        starts = np.flatnonzero(d[:, m] == 1)
        ends = np.flatnonzero(d[:, m] == -1)
        longest[m] = int((ends - starts).max())
    return count, longest


def _clean(x):
    """JSON-safe: numpy scalars and arrays to Python, non-finite floats to None, recursively."""
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, np.ndarray):
        return _clean(x.tolist())
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def summarize(obj: Trajectories | Motion | CoordinateTable, path: str | Path | None = None) -> dict:
    """A JSON-able description: ``kind``, ``frames``, ``rate``, ``names``, ``units``, ``up``,
    ``missing_samples`` (marker samples, not coordinates) and kind-specific details."""
    out: dict = {"file": None if path is None else Path(path).name,
                 "format": None if path is None else Path(path).suffix.lower().lstrip(".")}
    if isinstance(obj, Trajectories):
        validity = detect_invalid_samples(obj.positions, names=obj.names, rate=obj.rate)
        miss = obj.missing | validity.mask  # zeros, frozen and far samples are missing too
        count, longest = gap_runs(miss)
        n_miss = miss.sum(axis=0)
        F, M = miss.shape
        worst = int(np.argmax(longest)) if M else 0
        meta = obj.meta or {}
        out.update({
            "kind": "markers", "frames": F, "rate": obj.rate, "duration": (F - 1) / obj.rate if F else 0.0,
            "first_frame": obj.first_frame, "units": obj.source_units, "up": obj.source_up,
            "n_markers": M, "names": list(obj.names),
            "missing_samples": int(miss.sum()), "samples": int(F * M),
            "complete_frames": int((~miss).all(axis=1).sum()) if M else F,
            "markers_with_gaps": int(np.count_nonzero(count)),
            "markers_never_valid": [obj.names[m] for m in range(M) if F and n_miss[m] == F],
            "longest_gap": {"marker": obj.names[worst], "frames": int(longest[worst])} if M and longest.any()
            else None,
            "gaps": {obj.names[m]: {"missing": int(n_miss[m]), "gaps": int(count[m]), "longest": int(longest[m]),
                                    **{k: v for k, v in validity.report[obj.names[m]].items()
                                       if k in ("zero", "frozen", "far") and v}}
                     for m in range(M) if count[m]},
            "invalid_samples": {r: int(validity.reasons[r].sum()) for r in ("zero", "frozen", "far")},
        })
        mo = obj.model_outputs
        out["model_outputs"] = [] if mo is None else [{"name": n, "kind": k} for n, k in zip(mo.names, mo.kinds)]
        if meta.get("frame_guess"):
            out["frame_guess"] = meta["frame_guess"]
        if tuple(obj.source_names) != tuple(obj.names):
            out["source_names"] = list(obj.source_names)
        if "processor" in meta:
            out["processor"] = meta["processor"]
            out["storage"] = meta.get("storage")
        an = meta.get("analog")
        if an is not None:
            out["analog"] = {"channels": len(an["labels"]), "rate": an["rate"], "labels": list(an["labels"])}
        if "uniform_times" in meta:
            times = np.asarray(meta.get("times", ()))
            out["uniform_times"] = bool(meta["uniform_times"])
            if times.size:
                out["time_span"] = [float(times[0]), float(times[-1])]
                if not out["uniform_times"]:
                    out["duration"] = float(times[-1] - times[0])
        g = out.get("frame_guess") or {}
        if g.get("up") and not g.get("low_confidence") and g["up"] != obj.source_up and g["up_confidence"] >= 0.5:
            out["up_hint"] = g["up"]
    elif isinstance(obj, Motion):
        sk = obj.skeleton
        meta = obj.meta or {}
        out.update({
            "kind": "motion", "frames": obj.n_frames, "rate": obj.rate,
            "duration": obj.duration if obj.n_frames else 0.0,
            "units": meta.get("source_units", "m"), "up": meta.get("source_up", "Z"),
            "n_joints": sk.n_joints, "n_dofs": sk.n_dofs, "names": list(sk.joint_names),
            "end_sites": list(meta.get("bvh_end_sites", ())), "missing_samples": 0,
            "root_offset": meta.get("bvh_root_offset"), "units_guess": meta.get("units_guess"),
        })
    elif isinstance(obj, CoordinateTable):
        out.update({
            "kind": "coordinates", "frames": obj.n_frames, "rate": obj.rate,
            "duration": float(obj.times[-1] - obj.times[0]) if obj.n_frames else 0.0,
            "units": "rad/m", "up": None, "in_degrees": obj.in_degrees, "names": list(obj.names),
            "translations": [n for n, t in zip(obj.names, obj.is_translation) if t], "missing_samples": 0,
        })
    else:
        raise TypeError(f"cannot summarize a {type(obj).__name__}")
    return _clean(out)


def _names_line(names: list[str], limit: int = 12) -> str:
    shown = ", ".join(names[:limit])
    return shown + (f", … (+{len(names) - limit})" if len(names) > limit else "")


def format_summary(s: dict) -> str:
    """Human-readable rendering of :func:`summarize`'s dict."""
    lines = []
    kind = s["kind"]
    title = f"{s.get('file') or '<data>'}: {kind}"
    if s.get("processor"):
        title += f" (C3D, {s['processor']}, {s['storage']})"
    lines.append(title)
    rate = s.get("rate")
    rate_text = f"{rate:.6g} Hz" if rate else "an unknown rate"
    lines.append(f"  frames      {s['frames']} @ {rate_text} ({s['duration']:.3f} s)"
                 + (f", first frame {s['first_frame']}" if "first_frame" in s else ""))
    if kind in ("markers", "motion"):
        lines.append(f"  converted   from {s['units']}, {s['up']} up -> m, Z up")
    else:
        lines.append(f"  values      radians and metres (file in {'degrees' if s['in_degrees'] else 'radians'})")
    if kind == "markers":
        lines.append(f"  markers     {s['n_markers']}: {_names_line(s['names'])}")
        if "source_names" in s:
            dup = sorted({n for n in s["source_names"] if s["source_names"].count(n) > 1})
            if dup:
                lines.append(f"  duplicates  {', '.join(dup)} (renamed NAME#2, …)")
        total = max(s["samples"], 1)
        lines.append(f"  gaps        {s['missing_samples']} of {s['samples']} samples missing "
                     f"({100.0 * s['missing_samples'] / total:.1f} %); {s['markers_with_gaps']} markers with gaps; "
                     f"{s['complete_frames']} complete frames")
        if s.get("longest_gap"):
            lg = s["longest_gap"]
            lines.append(f"              longest gap {lg['frames']} frames ({lg['marker']})")
        if s["markers_never_valid"]:
            lines.append(f"              never seen: {_names_line(s['markers_never_valid'])}")
        if s.get("analog"):
            a = s["analog"]
            at = f"{a['rate']:.6g} Hz" if a.get("rate") else "an unknown rate"
            lines.append(f"  analog      {a['channels']} channels @ {at}")
        if s.get("uniform_times") is False:
            lines.append(f"  note        the time column does not follow the rate ({s['time_span'][0]:.4g}-"
                         f"{s['time_span'][1]:.4g} s); the file's times are kept")
        bad = s.get("invalid_samples") or {}
        if any(bad.values()):
            lines.append("              of them present in the file but not data: "
                         + ", ".join(f"{n} {k}" for k, n in bad.items() if n)
                         + " (masked before calibrating and fitting)")
        if s.get("model_outputs"):
            kinds: dict[str, int] = {}
            for o in s["model_outputs"]:
                kinds[o["kind"]] = kinds.get(o["kind"], 0) + 1
            lines.append(f"  outputs     {len(s['model_outputs'])} model outputs, not markers: "
                         + ", ".join(f"{n} {k}" for k, n in kinds.items()))
        g = s.get("frame_guess")
        if g:
            conf = min(g["up_confidence"], g["units_confidence"])
            level = "LOW confidence" if g.get("low_confidence") else f"confidence {conf:.2f}"
            lines.append(f"  frame       the data look {g['up']} up, {g.get('units') or 'no human-sized unit'} ({level}): "
                         + "; ".join(g.get("evidence", [])))
        if s.get("up_hint"):
            lines.append(f"  hint        the figure looks {s['up_hint']}-up; pass {up_option(s['up_hint'])} if it lies down")
    elif kind == "motion":
        lines.append(f"  joints      {s['n_joints']} ({len(s['end_sites'])} End Sites), {s['n_dofs']} channels: "
                     f"{_names_line(s['names'])}")
        g = s.get("units_guess")
        if g:
            text = g.get("note") or (f"guessed {g['units']}: " + "; ".join(g["evidence"]) if g.get("evidence")
                                     else f"guessed {g['units']} from the rest skeleton's size ({g['rest_size']:.4g})")
            lines.append(f"  units       {text}")
    else:
        lines.append(f"  coordinates {len(s['names'])}: {_names_line(s['names'])}")
    return "\n".join(lines)
