"""OpenSim's ScaleTool with this project's solver: scale factors from marker pairs (and the setup's
manual scales), the scaled model, marker placement on the static trial, and a scaled ``.osim`` that
OpenSim opens.

Steps, as OpenSim's: (1) the generic model, its markers replaced by the setup's marker-set file;
(2) each measurement's factor is the mean over its marker pairs of the distance in the static trial
(the mean over the scaler's frames of the per-frame distance) over the distance in the generic
model's default pose, applied to its bodies' axes; the manual scale set, in the setup's scaling order;
(3) the scaled model (:func:`mocap.osim.scaling.scale_model`); (4) the marker placer: IK of the
static pose (the placer's tasks, on the markers averaged over its time range), then every marker
that is not ``fixed`` and was seen moves to where the trial saw it, in its body's frame (the
coordinates' default values stay the generic model's, as OpenSim leaves them). Masses and inertias
are not scaled.

The static pose is solved to this project's tolerance, which can be tighter than OpenSim's marker
placer (on the Rajagopal static trial its pose has a 12 % lower IK cost), so the placed markers
differ from OpenSim's by millimetres where the static fit is loose (forearms, knees).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from mocap.errors import SpecificationError
from mocap.osim.kinematics import body_transforms, default_coordinates, marker_positions
from mocap.osim.marker_data import read_marker_data
from mocap.osim.model import Marker, OsimModel
from mocap.osim.reader import read_marker_set, read_osim
from mocap.osim.scaling import measurement_factor, scale_model
from mocap.osim.writer import write_scaled_osim
from retarget.opensim.fit import select_times
from retarget.opensim.ik import OpenSimIK, SolverOptions
from retarget.opensim.scale_setup import ScaleSetup, read_scale_setup

__all__ = ["ScaleResult", "place_markers", "scale_factors", "scale_opensim"]


@dataclasses.dataclass(frozen=True)
class ScaleResult:
    """factors: body -> (3,); model: scaled, markers placed; static_q: (C,) the static pose (None
    without a marker placer); marker_rms: metres, on the static pose before the markers moved."""

    factors: dict[str, np.ndarray]
    model: OsimModel
    static_q: np.ndarray | None
    marker_rms: float | None


def _trial_frames(path: Path, time_range: tuple[float, float] | None) -> dict[str, np.ndarray]:
    """Each marker's positions ``(F, 3)`` over the frames within ``time_range`` (NaN where missing)."""
    data = read_marker_data(path)
    frames = select_times(data.times, time_range)
    return {n: data.positions[frames, i] for i, n in enumerate(data.names)}


def _mean_positions(path: Path, time_range: tuple[float, float] | None) -> dict[str, np.ndarray]:
    """Each marker's mean position over the frames within ``time_range`` (markers never seen left out)."""
    data = read_marker_data(path)
    frames = select_times(data.times, time_range)
    p = data.positions[frames]  # (F, N, 3)
    seen = np.isfinite(p).all(axis=-1)  # (F, N)
    count = seen.sum(axis=0)
    mean = np.where(seen[..., None], p, 0.0).sum(axis=0) / np.maximum(count, 1)[:, None]
    mean[count == 0] = np.nan  # a marker never seen
    return {n: mean[i] for i, n in enumerate(data.names) if np.all(np.isfinite(mean[i]))}


def with_marker_set(model: OsimModel, markers: list[Marker]) -> OsimModel:
    """``model`` with ``markers`` replacing its markers of the same names and added to the rest."""
    new = {m.name: m for m in markers}
    unknown = sorted({m.body for m in markers} - set(model.bodies))
    if unknown:
        raise SpecificationError(f"the marker set names bodies not in the model: {', '.join(unknown)}")
    kept = [new.pop(m.name, m) for m in model.markers]
    return dataclasses.replace(model, markers=tuple(kept + list(new.values())))


def scale_factors(model: OsimModel, setup: ScaleSetup, trial: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Per-body factors (3,) from the setup's measurements and manual scales, in its scaling order;
    ``trial`` maps marker names to their positions over the scaler's frames, (F, 3) metres."""
    positions = marker_positions(model, default_coordinates(model))
    at = {m.name: positions[i] for i, m in enumerate(model.markers)}
    factors: dict[str, np.ndarray] = {}
    for step in setup.order:
        if step == "measurements":
            for m in setup.measurements:
                try:
                    f = measurement_factor(at, trial, m.pairs)
                except ValueError as exc:
                    raise SpecificationError(f"measurement {m.name!r}: {exc}") from None
                for body, axes in m.bodies.items():
                    factors.setdefault(body, np.ones(3))[list(axes)] = f
        elif step == "manualScale":
            for segment, scales in setup.manual.items():
                factors[segment] = np.array(scales, dtype=float)
        else:
            raise SpecificationError(f"unknown scaling step {step!r}; expected measurements or manualScale")
    # setups written for a family of models name bodies some members lack (gait2354's patellae):
    # OpenSim skips them, and so does this
    return {b: f for b, f in factors.items() if b in model.bodies}


def place_markers(model: OsimModel, trial: dict[str, np.ndarray], weights: dict[str, float], tasks,
                  options: SolverOptions | None = None) -> tuple[OsimModel, np.ndarray, float]:
    """IK of the static pose, then every unfixed marker seen moves onto the trial's position.
    Returns (model with placed markers, the static pose q (C,), marker RMS before the move)."""
    names = tuple(trial)
    positions = np.array([trial[n] for n in names])[None]
    # one frame: CasADi's virtual machine beats compiling a library for this scaled model (~10 s)
    options = options or SolverOptions(compile=False)
    result = OpenSimIK(model, weights, tasks, options=options).solve(names, positions, np.zeros(1))
    q = result.q[0]
    T = body_transforms(model, q)
    index = {b: i for i, b in enumerate(model.bodies)}
    moved = []
    for m in model.markers:
        if m.fixed or m.name not in trial:
            moved.append(m)
            continue
        Tb = T[index[m.body]]
        moved.append(Marker(m.name, m.body, Tb[:3, :3].T @ (trial[m.name] - Tb[:3, 3]), m.fixed))
    return dataclasses.replace(model, markers=tuple(moved)), q, float(result.rms[0])


def scale_opensim(setup: str | Path | ScaleSetup, *, model: str | Path | None = None,
                  static: str | Path | None = None, output: str | Path | None = None,
                  options: SolverOptions | None = None) -> ScaleResult:
    """Run a Scale setup; write the scaled, marker-placed ``.osim`` to ``output`` (default: none).

    model, static : override the setup's generic model and static trial (both the scaler's and the
    placer's marker file)
    """
    s = setup if isinstance(setup, ScaleSetup) else read_scale_setup(setup)
    model_path = Path(model) if model is not None else s.model_file
    if model_path is None:
        raise SpecificationError("give a generic model (.osim) or a Scale setup that names one")
    generic = read_osim(model_path)
    if s.marker_set_file is not None:
        generic = with_marker_set(generic, read_marker_set(s.marker_set_file))
    scaler_file = Path(static) if static is not None else s.marker_file
    if scaler_file is None:
        raise SpecificationError("give a static trial or a Scale setup that names one")
    factors = scale_factors(generic, s, _trial_frames(scaler_file, s.time_range)) if s.order else {}
    scaled = scale_model(generic, factors)
    q, rms = None, None
    if s.placer_apply:
        placer_file = Path(static) if static is not None else (s.placer_marker_file or scaler_file)
        trial = _mean_positions(placer_file, s.placer_time_range)
        scaled, q, rms = place_markers(scaled, trial, s.placer_weights, s.placer_tasks, options)
    if output is not None:
        # the coordinates' defaults stay the generic model's, as in OpenSim's output
        write_scaled_osim(model_path, output, factors, markers=scaled.markers)
    return ScaleResult(factors, scaled, q, rms)
