"""Which way is up and how long a unit is, decided from what a capture or a skeleton shows.

A file that states its units and up axis may still be wrong (a Z-up TRC read as OpenSim's Y up, a CMU
BVH whose unit is 1/0.45 inch): read that way, the fit looks perfect on garbage. So the data are asked:

Markers (:func:`guess_capture_frame`), in the file's own coordinates ``(F, M, 3)``:

* **named landmarks** — head and trunk markers above pelvis markers above foot markers (Plug-in Gait,
  Helen Hayes, OpenSim and Qualisys names, by :data:`LANDMARK_TOKENS`): the signed axis along which
  they are ordered is up; works on a static trial;
* **the floor** — along the true up axis the lowest marker of every frame is a foot on the floor: its
  height barely changes while the figure walks, and it is nearly still (a stance foot), while the
  highest marker moves with the body; along a horizontal axis the lowest marker travels with the walk;
* **the body's shape** — a standing person is far taller than wide: the per-frame extent along up is
  the largest.

A skeleton (:func:`guess_skeleton_frame`) is judged in its rest pose (or a median pose): head joints
above foot joints by name, else the direction in which its two longest symmetric chains (the legs)
hang from the root.

Units follow from the height: the vertical extent of the figure, in metres, must be a plausible human
size — 1.0–2.2 m from head to feet, 0.5–1.3 m from pelvis to feet when only the legs are marked — and
the unit is the standard one (m, dm, cm, mm, in, ft, or the CMU BVH unit 0.0254/0.45 m) that makes it so.

Every guess states its evidence and a confidence in [0, 1]; :attr:`FrameGuess.low_confidence` is True
where the data do not decide (a motionless unlabelled cloud, a skeleton without names that is not a
humanoid), and callers must then say so loudly instead of acting on it.
"""

from __future__ import annotations

import math
import re
import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mocap.nan_statistics import nanmedian
from mocap.units import UP_AXES, up_option, zup_from_up

__all__ = ["CANDIDATE_UNITS", "LANDMARK_TOKENS", "FrameGuess", "guess_capture_frame", "guess_skeleton_frame",
           "landmark_class", "upright_problem"]

#: Standard units a file may be in (metres per unit); ``cmu`` is the CMU BVH conversions' 1/0.45 inch.
CANDIDATE_UNITS = {"m": 1.0, "dm": 0.1, "cm": 0.01, "mm": 0.001, "in": 0.0254, "ft": 0.3048,
                   "cmu": 0.0254 / 0.45}

#: Name tokens of body landmarks (upper case, after removing a ``subject:`` prefix and side letters).
LANDMARK_TOKENS = {
    "head": ("HEAD", "HEA", "FHD", "BHD", "THEA", "FHEA", "RHEA", "LHEA", "TOP", "VERTEX", "SKULL", "EAR",
             "NOSE", "C7", "CLAV", "STRN", "STER", "T10", "SHO", "ACR", "NECK", "CHEST", "SPINE", "BAK", "OFF",
             "SCAP", "RBAK"),
    "pelvis": ("ASI", "PSI", "ASIS", "PSIS", "SACR", "SAC", "PV", "PELV", "PELVIS", "HIP", "GTR", "ILC",
               "HIPS", "VSAC"),
    "foot": ("TOE", "TOES", "HEE", "HEEL", "ANK", "MT", "MT1", "MT2", "MT5", "FT", "MMAL", "LMAL", "CAL",
             "FOOT", "TOEBASE", "FCC", "FM1", "FM2", "FM5", "MH1", "MH5", "ANKLE", "TO"),
}

#: Plausible vertical extents of a person, metres: whole body (head marked) and pelvis to feet.
HEIGHT_RANGE = {"body": (1.0, 2.2), "legs": (0.5, 1.3), "unknown": (0.45, 2.3)}

_AXIS_VECTORS = {u: np.linalg.inv(zup_from_up(u))[:, 2] for u in UP_AXES}  # the file axis that is up


@dataclass(frozen=True)
class FrameGuess:
    """A guess of a file's up axis and unit.

    up : one of :data:`mocap.units.UP_AXES` (``"Y"``, ``"-X"``, …), in the file's coordinates
    units : a name of :data:`CANDIDATE_UNITS`, or None where no unit makes the figure human-sized
    metres_per_unit : of ``units`` (NaN when None)
    height_m : vertical extent of the figure in metres with that unit (NaN when unknown)
    up_confidence, units_confidence : in [0, 1]
    evidence : sentences a user can check
    """

    up: str
    units: str | None
    metres_per_unit: float
    height_m: float
    up_confidence: float
    units_confidence: float
    evidence: tuple[str, ...]

    @property
    def confidence(self) -> float:
        return min(self.up_confidence, self.units_confidence)

    @property
    def low_confidence(self) -> bool:
        """The data do not decide: do not act on this guess without saying so."""
        return self.confidence < 0.5

    def describe(self) -> str:
        unit = self.units or "no human-sized unit"
        level = "LOW confidence" if self.low_confidence else f"confidence {self.confidence:.2f}"
        return f"looks {self.up} up, {unit} ({level}): " + "; ".join(self.evidence)

    def to_dict(self) -> dict:
        return {"up": self.up, "units": self.units,
                "metres_per_unit": None if math.isnan(self.metres_per_unit) else self.metres_per_unit,
                "height_m": None if math.isnan(self.height_m) else self.height_m,
                "up_confidence": self.up_confidence, "units_confidence": self.units_confidence,
                "low_confidence": self.low_confidence, "evidence": list(self.evidence)}


def landmark_class(name: str) -> str | None:
    """``"head"``, ``"pelvis"``, ``"foot"`` or None for a marker or joint name (``A22:RHEE`` → foot)."""
    bare = str(name).rsplit(":", 1)[-1].strip()
    words = [w for w in re.split(r"[^A-Za-z0-9]+|(?<=[a-z])(?=[A-Z])", bare) if w]
    candidates = set()
    for w in words:
        up = w.upper()
        candidates.add(up)
        # side letters: RHEE, L_ANK, RightToeBase, left_foot
        for prefix in ("RIGHT", "LEFT", "R", "L"):
            if up.startswith(prefix) and len(up) > len(prefix):
                candidates.add(up[len(prefix):])
        for suffix in ("_R", "_L", "R", "L"):
            if up.endswith(suffix) and len(up) > len(suffix) + 1:
                candidates.add(up[: -len(suffix)])
    for cls in ("foot", "pelvis", "head"):
        if candidates & set(LANDMARK_TOKENS[cls]):
            return cls
    return None


class _quiet(warnings.catch_warnings):
    """NaN-aware reductions over gaps without numpy's 'empty slice' warnings (the answer is NaN)."""

    def __enter__(self):
        out = super().__enter__()
        warnings.simplefilter("ignore", RuntimeWarning)
        return out


# --- units from a height ----------------------------------------------------------------------------
def _units_for_height(extent: float, kind: str, declared: float | None) -> tuple[str | None, float, float, str]:
    """``(unit, metres per unit, confidence, evidence)`` making ``extent`` (file units) a human height."""
    lo, hi = HEIGHT_RANGE[kind]
    if not (math.isfinite(extent) and extent > 0):
        return None, math.nan, 0.0, "the figure has no vertical extent"
    fits = [(n, s) for n, s in CANDIDATE_UNITS.items() if lo <= extent * s <= hi]
    what = {"body": "head to feet", "legs": "pelvis to feet", "unknown": "the figure"}[kind]
    if declared is not None and lo <= extent * declared <= hi:
        name = next((n for n, s in CANDIDATE_UNITS.items() if math.isclose(s, declared, rel_tol=1e-9)), None)
        others = [n for n, s in fits if not math.isclose(s, declared, rel_tol=1e-9)]
        conf = 0.95 if not others else 0.8
        return (name or f"{declared:.6g}"), declared, conf, (
            f"{what} spans {extent * declared:.2f} m in the stated unit, a plausible human size")
    if not fits:
        return None, math.nan, 0.0, (f"{what} spans {extent:.4g} file units: no standard unit makes that "
                                     f"{lo:g}-{hi:g} m")
    # prefer the unit that puts the figure nearest the middle of the range (in log scale)
    mid = math.sqrt(lo * hi)
    fits.sort(key=lambda ns: abs(math.log(extent * ns[1] / mid)))
    name, s = fits[0]
    conf = 0.9 if len(fits) == 1 else 0.55
    note = "" if len(fits) == 1 else f" (also plausible: {', '.join(n for n, _ in fits[1:])})"
    return name, s, conf, f"{what} spans {extent * s:.2f} m if the unit is {name}{note}"


# --- markers -----------------------------------------------------------------------------------------
def _landmark_order(p: np.ndarray, classes: list[str | None]) -> tuple[np.ndarray, dict[str, int]] | None:
    """Per candidate axis, how far head/pelvis landmarks sit above foot landmarks (file units, median)."""
    idx = {c: [m for m, k in enumerate(classes) if k == c] for c in ("head", "pelvis", "foot")}
    counts = {c: len(v) for c, v in idx.items()}
    if not idx["foot"] or not (idx["head"] or idx["pelvis"]):
        return None
    with _quiet():
        centre = {c: nanmedian(np.nanmean(p[:, v], axis=1), axis=0) for c, v in idx.items() if v}
    upper = centre.get("head", centre.get("pelvis"))
    if upper is None or not np.all(np.isfinite(upper)) or not np.all(np.isfinite(centre["foot"])):
        return None
    return upper - centre["foot"], counts


def _floor_scores(p: np.ndarray, rate: float | None) -> dict[str, float]:
    """Per signed axis: how floor-like the per-frame lowest marker is (0 – 1).

    Along up, the lowest marker is a planted foot: its height varies little over the trial compared
    with how far the figure travels, and it is slower than the highest marker (the head, moving with the
    body). Along a horizontal axis the lowest marker travels with the walk.
    """
    out = {}
    valid = np.isfinite(p).all(axis=-1)
    enough = valid.sum(axis=1) >= 3
    q = p[enough]
    if q.shape[0] < 10:
        return dict.fromkeys(UP_AXES, 0.5)
    with _quiet():
        travel = float(np.nanmax(np.ptp(nanmedian(q, axis=1), axis=0)))  # how far the figure moves
    rows = np.arange(q.shape[0])
    for u in ("Z", "Y", "X"):  # each axis and its opposite: the lowest marker along -u is the highest along u
        h = q @ _AXIS_VECTORS[u]  # (F, M), NaN where missing; `enough` leaves every row a finite value
        ends = (np.argmin(np.where(np.isnan(h), np.inf, h), axis=1), np.argmax(np.where(np.isnan(h), -np.inf, h), axis=1))
        with _quiet():
            spread = [float(np.nanstd(h[rows, i])) for i in ends]
            speed = [float(nanmedian(np.linalg.norm(np.diff(q[rows, i], axis=0), axis=1))) for i in ends]
        for sign, (lo, hi) in (("", (0, 1)), ("-", (1, 0))):
            v_low, v_high = speed[lo], speed[hi]
            still = v_high / (v_high + v_low) if (v_high + v_low) > 0 else 0.5
            flat = 1.0 / (1.0 + spread[lo] / max(0.05 * travel, 1e-12)) if travel > 0 else 0.5
            out[sign + u] = 0.5 * still + 0.5 * flat
    return {u: out[u] for u in UP_AXES}


def _guess_capture_frame(positions_file: np.ndarray, names: Sequence[str] = (), *, rate: float | None = None,
                        declared_metres_per_unit: float | None = None) -> FrameGuess:
    """Guess the up axis and unit of a marker capture.

    Parameters
    ----------
    positions_file : ndarray (F, M, 3), the file's own coordinates and units; NaN where missing (model
        outputs — joint angles, forces — must not be in it)
    names : (M,) marker labels, used for the landmark evidence (optional)
    rate : frames per second (optional; only the order of frames is used)
    declared_metres_per_unit : the file's stated unit, kept when it makes the figure human-sized

    Returns
    -------
    FrameGuess
    """
    p = np.asarray(positions_file, dtype=float)
    if p.ndim != 3 or p.shape[-1] != 3 or p.shape[0] == 0 or not np.isfinite(p).any():
        return FrameGuess("Z", None, math.nan, math.nan, 0.0, 0.0, ("no marker samples to judge",))
    p = np.where(np.isfinite(p).all(axis=-1, keepdims=True), p, np.nan)
    evidence: list[str] = []
    classes: list[str | None] = ([landmark_class(n) for n in names] if len(names) == p.shape[1]
                                 else [None] * p.shape[1])
    scores = dict.fromkeys(UP_AXES, 0.0)
    order = _landmark_order(p, classes)
    named = False
    if order is not None:
        d, counts = order
        norm = float(np.linalg.norm(d))
        if norm > 0:
            named = True
            for u in UP_AXES:
                scores[u] += 2.0 * float(d @ _AXIS_VECTORS[u]) / norm  # cosine, weighted above the rest
            best = max(UP_AXES, key=lambda u: float(d @ _AXIS_VECTORS[u]))
            upper = "head/trunk" if counts["head"] else "pelvis"
            evidence.append(f"{counts['head'] + counts['pelvis']} {upper} markers sit above {counts['foot']} "
                            f"foot markers along {best}")
    with _quiet():
        extent = nanmedian(np.nanmax(p, axis=1) - np.nanmin(p, axis=1), axis=0)  # (3,) per-frame extent
    if np.all(np.isfinite(extent)) and extent.max() > 0:
        for u in UP_AXES:
            axis = int(np.argmax(np.abs(_AXIS_VECTORS[u])))
            scores[u] += 0.5 * float(extent[axis] / extent.max())
    floor = _floor_scores(p, rate)
    for u in UP_AXES:
        scores[u] += floor[u]
    ranked = sorted(UP_AXES, key=lambda u: scores[u], reverse=True)
    up, second = ranked[0], ranked[1]
    margin = scores[up] - scores[second]
    evidence.append(f"the lowest marker of each frame behaves like a foot on the floor along {up} "
                    f"(score {floor[up]:.2f}, next {max(floor[u] for u in UP_AXES if u != up):.2f})")
    up_conf = float(np.clip(0.5 + margin / (2.0 if named else 0.6), 0.0, 1.0))
    if not named:
        # without names only the floor tells up from down: the sign needs a clear difference
        opposite = up[1:] if up.startswith("-") else f"-{up}"
        sign_margin = floor[up] - floor[opposite]
        if sign_margin < 0.15:
            up_conf = min(up_conf, 0.45)
            evidence.append("no named landmarks, and the floor does not tell up from down clearly: the sign "
                            "of the vertical is not determined")
    axis = int(np.argmax(np.abs(_AXIS_VECTORS[up])))
    height = float(extent[axis]) if np.all(np.isfinite(extent)) else math.nan
    kind = "unknown"
    if named and order is not None:
        kind = "body" if order[1]["head"] else "legs"
    units, s, units_conf, why = _units_for_height(height, kind, declared_metres_per_unit)
    if kind == "unknown":  # without landmark names nothing says this is a person of human height
        units_conf = min(units_conf, 0.45)
    evidence.append(why)
    return FrameGuess(up, units, s, height * s if units else math.nan, up_conf, units_conf, tuple(evidence))


# --- skeletons ---------------------------------------------------------------------------------------
def _guess_skeleton_frame(rest_positions_file: np.ndarray, joint_names: Sequence[str], parents: npt.ArrayLike,
                         *, declared_metres_per_unit: float | None = None) -> FrameGuess:
    """Guess the up axis and unit of a skeleton from its joint positions in a standing pose.

    Parameters
    ----------
    rest_positions_file : ndarray (J, 3), joint origins in the file's coordinates and units (the rest pose
        drawn by a BVH's OFFSETs, or a median pose of the motion)
    joint_names : (J,)
    parents : (J,) parent index, −1 for the root
    declared_metres_per_unit : a stated unit, kept when it makes the figure human-sized

    Returns
    -------
    FrameGuess
    """
    x = np.asarray(rest_positions_file, dtype=float)
    parent = np.asarray(parents, dtype=int)
    if x.ndim != 2 or x.shape[1] != 3 or x.shape[0] < 2 or not np.isfinite(x).all():
        return FrameGuess("Y", None, math.nan, math.nan, 0.0, 0.0, ("no skeleton to judge",))
    evidence: list[str] = []
    classes = [landmark_class(n) for n in joint_names]
    heads = [j for j, c in enumerate(classes) if c == "head"]
    feet = [j for j, c in enumerate(classes) if c == "foot"]
    if heads and feet:
        d = x[heads].mean(axis=0) - x[feet].mean(axis=0)
        conf_base = 0.95
        evidence.append(f"head joints ({joint_names[heads[0]]}…) are above foot joints ({joint_names[feet[0]]}…)")
    else:
        # the legs: the two leaves farthest from the root, on chains of nearly equal length
        root = int(np.flatnonzero(parent < 0)[0])
        leaves = [j for j in range(len(parent)) if j not in set(parent.tolist())]
        dist = np.linalg.norm(x[leaves] - x[root], axis=1)
        if len(leaves) < 3:
            return FrameGuess("Y", None, math.nan, math.nan, 0.0, 0.0, ("fewer than 3 chains: not a figure",))
        order = np.argsort(dist)[::-1]
        a, b = leaves[order[0]], leaves[order[1]]
        d = x[root] - 0.5 * (x[a] + x[b])  # from between the feet up to the root
        # names are the evidence that this is a person at all; without them the guess is only a hint
        conf_base = 0.45 if abs(dist[order[0]] - dist[order[1]]) < 0.1 * dist[order[0]] else 0.3
        evidence.append(f"no head/foot names: the two farthest leaves ({joint_names[a]}, {joint_names[b]}) "
                        "are taken as the feet")
    norm = float(np.linalg.norm(d))
    if norm == 0:
        return FrameGuess("Y", None, math.nan, math.nan, 0.0, 0.0, ("head and feet coincide",))
    cos = {u: float(d @ _AXIS_VECTORS[u]) / norm for u in UP_AXES}
    up = max(UP_AXES, key=lambda u: cos[u])
    up_conf = conf_base * float(np.clip((cos[up] - 0.5) / 0.4, 0.0, 1.0))
    if cos[up] < 0.9:
        evidence.append(f"the body axis is {math.degrees(math.acos(min(1.0, cos[up]))):.0f}° from {up}")
    axis = int(np.argmax(np.abs(_AXIS_VECTORS[up])))
    height = float(np.ptp(x[:, axis]))
    kind = "body" if heads and feet else "unknown"
    units, s, units_conf, why = _units_for_height(height, kind, declared_metres_per_unit)
    if kind == "unknown":  # a car or a robot is not of human height
        units_conf = min(units_conf, 0.45)
    evidence.append(why)
    return FrameGuess(up, units, s, height * s if units else math.nan, up_conf, units_conf, tuple(evidence))


def upright_problem(positions: np.ndarray, names: Sequence[str], *, read_up: str = "Z") -> str | None:
    """Why a capture already in the internal frame (metres, Z up) does not stand up, or None.

    ``positions (F, M, 3)`` internal; ``read_up`` the up axis the file was read with. Only a confident
    guess counts (a robot's unlabelled markers say nothing); the message names the evidence and the
    ``--up`` that would have read the file upright.
    """
    g = _guessed(_guess_capture_frame, positions, names)
    if g.up_confidence < 0.5 or g.up == "Z":
        return None
    # the data's up, as an axis of the file: internal = C · file, so file_up = Cᵀ · internal_up
    file_vec = zup_from_up(read_up).T @ _AXIS_VECTORS[g.up]
    file_up = max(UP_AXES, key=lambda u: float(file_vec @ _AXIS_VECTORS[u]))
    return (f"the capture does not stand up as read ({read_up} up): the markers look {file_up} up in the file "
            f"({'; '.join(g.evidence[:2])}); read it with {up_option(file_up)}")


def _guessed(fn, *args, **kwargs) -> FrameGuess:
    """``fn(*args, **kwargs)`` without numpy's floating-point warnings: a file may hold values near
    ±1e308 (a damaged one, or an exporter's "missing"), whose products overflow to inf and lose the vote."""
    with np.errstate(all="ignore"), _quiet():
        return fn(*args, **kwargs)


def guess_capture_frame(positions_file: np.ndarray, names: Sequence[str] = (), *, rate: float | None = None,
                        declared_metres_per_unit: float | None = None) -> FrameGuess:
    """Guess the up axis and unit of a marker capture (see :func:`_guess_capture_frame` for the
    parameters: ``(F, M, 3)`` file coordinates, labels, rate, the stated unit)."""
    return _guessed(_guess_capture_frame, positions_file, names, rate=rate,
                    declared_metres_per_unit=declared_metres_per_unit)


def guess_skeleton_frame(rest_positions_file: np.ndarray, joint_names: Sequence[str], parents: npt.ArrayLike,
                         *, declared_metres_per_unit: float | None = None) -> FrameGuess:
    """Guess the up axis and unit of a skeleton in a standing pose (see :func:`_guess_skeleton_frame`:
    ``(J, 3)`` joint origins in file coordinates, names, parents, the stated unit)."""
    return _guessed(_guess_skeleton_frame, rest_positions_file, joint_names, parents,
                    declared_metres_per_unit=declared_metres_per_unit)
