"""Benchmark of the cleaning stage (:mod:`mocap.clean`) against synthetic truth and on real files.

Synthetic part: ``mocap.synth`` walk, run and jump of the ``human`` rig at 120 Hz, σ = 2 mm noise,
10 % of the samples in gaps (30 % of them 0.5–2 s long), 5 label swaps and 20 spikes, seeds 1–5.
Each capture is cleaned with the true marker set and the true poses (kinematic fill from the truth)
and measured against ``truth``:

* spike detection precision and recall (``spike_mask``);
* the share of swapped samples restored to the right label (``swap_mask``, ``swap_events``): the
  sample at (frame, marker) is the true marker's own measurement again (or missing, where the true
  marker was missing);
* fill RMS against ``markers_clean`` per method and gap length — as the pipeline chose them, and
  each method alone on every gap it can fill (spline within its bound, rigid where three donors
  are measured, kinematic with the true ``q`` and with ``q`` fitted by ``retarget.ik.MarkerIK`` on the
  cleaned capture); and the spline's fits through the noise-free truth on the same samples, the part
  of its error that is the motion between the gap's sides and not the noise;
* IK joint-angle error against the truth before and after cleaning.

Real part (cross-validation): ``opensim_walking5.c3d`` and OpenSim's ``subject01_walk1.trc`` are
cleaned (no marker set: segments from co-rigidity); then windows of measured samples of given
lengths are hidden, filled by each method and compared with what was measured.

    python bench/clean.py [--seeds 5] [--motions walk,run,jump] [--no-ik] [--no-real]

Prints tables; the LAST LINE is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mocap.clean import (
    CleanOptions,
    clean_trajectories,
    kinematic_fill,
    rigid_fill,
    spline_fill,
)
from mocap.clean.runs import run_lengths
from mocap.clean.segments import segment_of
from mocap.markers import Trajectories
from mocap.synth import ArtifactSpec, CaptureSpec, MotionSpec, synthesize

BINS = ((1, 3), (4, 6), (7, 10), (11, 30), (31, 60), (61, 120), (121, 240))
REAL = (("walking5.c3d", ROOT / "tests/data/real/c3d/opensim_walking5.c3d"),
        ("subject01_walk1.trc", ROOT / "tests/data/opensim/subject01_walk1.trc"))


def _bin_name(b: tuple[int, int]) -> str:
    return f"{b[0]}-{b[1]}"


class Acc:
    """Sums of squared errors per (method, bin)."""

    def __init__(self) -> None:
        self.sq: dict[tuple[str, str], float] = {}
        self.n: dict[tuple[str, str], int] = {}
        self.unc: dict[str, list[float]] = {}
        self.err: dict[str, list[float]] = {}

    def add(self, method: str, err: np.ndarray, gap_len: np.ndarray, mask: np.ndarray, unc: np.ndarray | None = None):
        for b in BINS:
            k = mask & (gap_len >= b[0]) & (gap_len <= b[1]) & np.isfinite(err)
            if k.any():
                key = (method, _bin_name(b))
                self.sq[key] = self.sq.get(key, 0.0) + float(np.sum(err[k] ** 2))
                self.n[key] = self.n.get(key, 0) + int(k.sum())
        k = mask & np.isfinite(err)
        key2 = method + " ≤10"
        k10 = k & (gap_len <= 10)
        if k10.any():
            self.sq[(key2, "all")] = self.sq.get((key2, "all"), 0.0) + float(np.sum(err[k10] ** 2))
            self.n[(key2, "all")] = self.n.get((key2, "all"), 0) + int(k10.sum())
        self.sq[(method, "all")] = self.sq.get((method, "all"), 0.0) + float(np.sum(err[k] ** 2))
        self.n[(method, "all")] = self.n.get((method, "all"), 0) + int(k.sum())
        if unc is not None:
            self.unc.setdefault(method, []).extend(unc[k].tolist())
            self.err.setdefault(method, []).extend(err[k].tolist())

    def table(self, title: str) -> dict:
        methods = list(dict.fromkeys(m for m, _ in self.sq))
        cols = [_bin_name(b) for b in BINS] + ["all"]
        print(f"\n{title}: RMS mm (samples) per gap length in frames")
        print("| method | " + " | ".join(cols) + " |")
        print("|---" * (len(cols) + 1) + "|")
        out: dict = {}
        for m in methods:
            cells = []
            for c in cols:
                if (m, c) in self.n:
                    rms = 1000.0 * np.sqrt(self.sq[(m, c)] / self.n[(m, c)])
                    cells.append(f"{rms:.2f} ({self.n[(m, c)]})")
                    out.setdefault(m, {})[c] = {"rms_mm": round(float(rms), 3), "n": self.n[(m, c)]}
                else:
                    cells.append("–")
            print(f"| {m} | " + " | ".join(cells) + " |")
        for m, u in self.unc.items():
            e = np.array(self.err[m])
            uu = np.array(u)
            ratio = float(np.sqrt(np.mean(e**2)) / np.sqrt(np.mean(uu**2))) if uu.size else float("nan")
            cover = float(np.mean(e <= 2 * uu)) if uu.size else float("nan")
            print(f"  {m}: actual RMS / estimated RMS = {ratio:.2f}; share with error ≤ 2 × estimate = {cover:.3f}")
            out.setdefault(m, {})["estimate"] = {"rms_ratio": round(ratio, 3), "within_2x": round(cover, 4)}
        return out


def _gap_lengths(present: np.ndarray) -> np.ndarray:
    return np.stack([run_lengths(~present[:, m]) for m in range(present.shape[1])], axis=1)


def synthetic(motions, seeds, do_ik: bool) -> dict:
    o = CleanOptions()
    pipe, alone = Acc(), Acc()
    spikes = np.zeros(3, dtype=int)  # tp, fp, fn
    swaps = np.zeros(2, dtype=int)  # restored, total
    ik_rows = []
    per_case = []
    t_clean = []
    ik = None
    for motion in motions:
        for seed in seeds:
            spec = CaptureSpec(motion=MotionSpec(motion), artifacts=ArtifactSpec(
                noise_mm=2.0, gap_fraction=0.10, long_gap_share=0.3, long_gap_seconds=(0.5, 2.0), swaps=5, spikes=20))
            traj, truth = synthesize(spec, rng=seed)
            ms = truth.subject().markers
            t0 = time.perf_counter()
            r = clean_trajectories(traj, marker_set=ms, q=truth.q, options=o)
            t_clean.append(time.perf_counter() - t0)
            spk = np.zeros(traj.positions.shape[:2], dtype=bool)
            for e in r.events_of("spike"):
                spk[e.start, traj.index(e.markers[0])] = True
            tp, fp, fn = int((spk & truth.spike_mask).sum()), int((spk & ~truth.spike_mask).sum()), \
                int((~spk & truth.spike_mask).sum())
            spikes += (tp, fp, fn)
            measured_true = truth.markers_clean + truth.soft_tissue + truth.noise
            cleaned = r.trajectories.positions
            pre_fill = np.where(r.mask("measured")[..., None], cleaned, np.nan)
            same = (np.linalg.norm(pre_fill - measured_true, axis=-1) < 1e-9) | \
                (np.isnan(pre_fill[..., 0]) & np.isnan(measured_true[..., 0]))
            sw = truth.swap_mask
            swaps += (int(same[sw].sum()), int(sw.sum()))
            wrong = int((r.mask("measured") & ~same).sum())
            present = r.mask("measured")
            gl = _gap_lengths(present)
            err = np.linalg.norm(cleaned - truth.markers_clean, axis=-1)
            for m in ("spline", "rigid", "kinematic"):
                pipe.add(m, err, gl, r.mask(m), r.uncertainty)
            # each method alone on every gap it can fill
            todo = ~present
            limit = int(np.floor(o.spline_max_gap_s * traj.rate + 1e-9))
            mates = segment_of(tuple(tuple(traj.index(n) for n in g) for g in r.report["segments"]), traj.n_markers)
            v, u, got = spline_fill(pre_fill, present, todo & (gl <= limit), max_frames=limit,
                                    context=o.spline_context)
            alone.add("spline", np.linalg.norm(v - truth.markers_clean, axis=-1), gl, got, u)
            # the same fits on the noise-free truth: what a cubic through the gap's sides cannot know
            v, u, got = spline_fill(truth.markers_clean, present, todo & (gl <= limit), max_frames=limit,
                                    context=o.spline_context)
            alone.add("spline, noise-free sides", np.linalg.norm(v - truth.markers_clean, axis=-1), gl, got)
            v, u, got = rigid_fill(pre_fill, present, todo, mates, reference=o.rigid_reference_frames)
            alone.add("rigid", np.linalg.norm(v - truth.markers_clean, axis=-1), gl, got, u)
            v, u, got = kinematic_fill(pre_fill, present, todo, ms.skeleton, ms, truth.q, traj.names)
            alone.add("kinematic (true q)", np.linalg.norm(v - truth.markers_clean, axis=-1), gl, got, u)
            row = {"motion": motion, "seed": seed, "spikes_tp": tp, "spikes_fp": fp, "spikes_fn": fn,
                   "swap_restored": int(same[sw].sum()), "swap_samples": int(sw.sum()), "measured_wrong": wrong,
                   "seconds": round(t_clean[-1], 2)}
            if do_ik:
                from retarget.ik import MarkerIK
                from retarget.metrics import joint_angle_error

                ik = ik if ik is not None and ik.marker_set is ms else MarkerIK(ms)
                rot = ms.skeleton.dof_is_rotation
                fits = {}
                for name, tr in (("raw", traj),
                                 ("cleaned", Trajectories(traj.names, pre_fill, traj.rate)),
                                 ("cleaned+filled", Trajectories(traj.names, np.where(
                                     (r.mask("spline") | r.mask("rigid") | present)[..., None], cleaned, np.nan),
                                     traj.rate))):
                    q = ik.solve(tr).q
                    fits[name] = q
                    row[f"ik_{name}_deg"] = round(float(np.degrees(joint_angle_error(q, truth.q, rot).mean())), 4)
                v, u, got = kinematic_fill(pre_fill, present, todo, ms.skeleton, ms, fits["cleaned"], traj.names)
                alone.add("kinematic (fitted q)", np.linalg.norm(v - truth.markers_clean, axis=-1), gl, got, u)
                ik_rows.append(row)
            per_case.append(row)
            print(f"  {motion} seed {seed}: {row}", flush=True)
    P = spikes[0] / max(1, spikes[0] + spikes[1])
    R = spikes[0] / max(1, spikes[0] + spikes[2])
    share = swaps[0] / max(1, swaps[1])
    print("\nDetection over all synthetic captures")
    print("| spikes true | detected right | false | missed | precision | recall | swapped samples | restored | share |")
    print("|---|---|---|---|---|---|---|---|---|")
    print(f"| {spikes[0] + spikes[2]} | {spikes[0]} | {spikes[1]} | {spikes[2]} | {P:.4f} | {R:.4f} | {swaps[1]} | "
          f"{swaps[0]} | {share:.4f} |")
    out = {"spike_precision": round(float(P), 4), "spike_recall": round(float(R), 4),
           "spikes": {"tp": int(spikes[0]), "fp": int(spikes[1]), "fn": int(spikes[2])},
           "swap_restored_share": round(float(share), 4), "swap_samples": int(swaps[1]),
           "clean_seconds_median": round(float(np.median(t_clean)), 2),
           "fill_pipeline": pipe.table("Fills as the pipeline chose them (spline → rigid → kinematic with true q)"),
           "fill_alone": alone.table("Each method alone on every gap it can fill"), "cases": per_case}
    if ik_rows:
        print("\nIK joint-angle error against the truth, mean over rotation DOFs and frames (degrees)")
        print("| motion | seed | raw | cleaned | cleaned + spline/rigid fills | worse? |")
        print("|---|---|---|---|---|---|")
        for row in ik_rows:
            worse = "yes" if min(row["ik_cleaned_deg"], row["ik_cleaned+filled_deg"]) > row["ik_raw_deg"] else "no"
            print(f"| {row['motion']} | {row['seed']} | {row['ik_raw_deg']:.3f} | {row['ik_cleaned_deg']:.3f} | "
                  f"{row['ik_cleaned+filled_deg']:.3f} | {worse} |")
    return out


def cross_validate(name: str, path: Path, rng: np.random.Generator, lengths=(2, 5, 10, 25, 50, 100, 200),
                   windows: int = 60) -> dict:
    from mocap.io import load

    traj = load(path)
    o = CleanOptions()
    t0 = time.perf_counter()
    r = clean_trajectories(traj, options=o)
    secs = time.perf_counter() - t0
    present = r.mask("measured")
    pos = np.where(present[..., None], r.trajectories.positions, np.nan)
    F, M = present.shape
    mates = segment_of(tuple(tuple(traj.index(n) for n in g) for g in r.report["segments"]), M)
    limit = int(np.floor(o.spline_max_gap_s * traj.rate + 1e-9))
    print(f"\n{name}: {F} frames × {M} markers at {traj.rate:g} Hz, {int((~traj.missing).sum())} samples measured "
          f"({100 * traj.missing.mean():.1f} % missing); cleaning took {secs:.1f} s; events: "
          f"{ {k: len(r.events_of(k)) for k in ('spike', 'swap', 'zero', 'frozen')} }; rigid segments: "
          f"{r.report['segments']}; spline bound {limit} frames")
    rows: dict = {}
    print("| hidden gap (frames) | ms | spline RMS mm (n) | rigid RMS mm (n) | spline est. RMS | rigid est. RMS |")
    print("|---|---|---|---|---|---|")
    ctx = o.spline_context
    for L in lengths:
        hide = np.zeros((F, M), dtype=bool)
        count = 0
        for _ in range(windows * 20):
            if count >= windows:
                break
            m = int(rng.integers(M))
            a = int(rng.integers(ctx, max(ctx + 1, F - L - ctx)))
            if a + L + ctx > F or not present[a - ctx:a + L + ctx, m].all() or hide[a - ctx:a + L + ctx, m].any():
                continue
            hide[a:a + L, m] = True
            count += 1
        if count == 0:
            continue
        pres = present & ~hide
        cell = {}
        for meth in ("spline", "rigid"):
            if meth == "spline":
                v, u, got = spline_fill(pos, pres, hide, max_frames=L, context=ctx)
            else:
                v, u, got = rigid_fill(pos, pres, hide, mates, reference=o.rigid_reference_frames)
            e = np.linalg.norm(v - pos, axis=-1)[got]
            cell[meth] = (float(np.sqrt(np.mean(e**2))) * 1e3 if e.size else None, int(e.size),
                          float(np.sqrt(np.mean(u[got] ** 2))) * 1e3 if e.size else None)
        fmt = [f"{c[0]:.2f} ({c[1]})" if c[0] is not None else f"– ({c[1]})" for c in (cell["spline"], cell["rigid"])]
        est = [f"{c[2]:.2f}" if c[2] is not None else "–" for c in (cell["spline"], cell["rigid"])]
        flag = "" if L <= limit else " (beyond the spline bound)"
        print(f"| {L}{flag} | {1000 * L / traj.rate:.0f} | {fmt[0]} | {fmt[1]} | {est[0]} | {est[1]} |")
        rows[str(L)] = {m: {"rms_mm": None if c[0] is None else round(c[0], 3), "n": c[1],
                            "estimate_rms_mm": None if c[2] is None else round(c[2], 3)} for m, c in cell.items()}
    return {"frames": F, "markers": M, "rate": traj.rate, "clean_seconds": round(secs, 2),
            "events": {k: len(r.events_of(k)) for k in ("spike", "swap", "zero", "frozen")},
            "segments": r.report["segments"], "cv": rows}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--motions", default="walk,run,jump")
    ap.add_argument("--no-ik", action="store_true")
    ap.add_argument("--no-real", action="store_true")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    result: dict = {"synthetic": synthetic(args.motions.split(","), range(1, args.seeds + 1), not args.no_ik)}
    if not args.no_real:
        rng = np.random.default_rng(17)
        result["real"] = {name: cross_validate(name, path, rng) for name, path in REAL}
    result["seconds"] = round(time.perf_counter() - t0, 1)
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
