"""One call for the CLI: OpenSim's IK setup (or a model and a trial alone) solved with this project's
solver, with OpenSim's outputs written.

>>> from retarget.opensim import fit_opensim
>>> report = fit_opensim("walk.trc", model="subject.osim", setup="Setup_IK.xml",
...                      output="walk_ik.mot")                              # doctest: +SKIP
>>> report["marker_rms_mm"]["mean"]                                          # doctest: +SKIP
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mocap.errors import SpecificationError
from mocap.io import mot
from mocap.markers import Trajectories
from mocap.osim.marker_data import marker_data_from_trajectories, read_marker_data
from mocap.osim.model import OsimModel
from mocap.osim.reader import read_osim
from retarget.opensim.ik import IKResult, OpenSimIK, SolverOptions
from retarget.opensim.output import write_marker_errors, write_motion
from retarget.opensim.setup import IKSetup, read_ik_setup

__all__ = ["coordinate_file_values", "errors_path_for", "fit_opensim", "report", "select_times"]


def select_times(times: np.ndarray, time_range: tuple[float, float] | None) -> np.ndarray:
    """Indices of the frames within ``time_range`` (inclusive, to 1 µs), as OpenSim's IK takes them."""
    times = np.asarray(times, dtype=float)
    if time_range is None:
        return np.arange(times.size)
    lo, hi = time_range
    keep = np.flatnonzero((times >= lo - 1e-6) & (times <= hi + 1e-6))
    if keep.size == 0:
        raise SpecificationError(f"no frames within the time range {lo}–{hi} s (the trial covers "
                                 f"{times[0]:.4g}–{times[-1]:.4g} s)")
    return keep


def errors_path_for(output: str | Path) -> Path:
    """OpenSim's name for the marker-error table beside a motion ``walk_ik.mot``: ``walk_ik_marker_errors.sto``
    (``_ik`` is not doubled)."""
    out = Path(output)
    stem = out.stem.removesuffix("_ik")
    return out.with_name(f"{stem}_ik_marker_errors.sto")


def fit_opensim(trial: str | Path | Trajectories | None = None, *, model: str | Path | OsimModel | None = None,
                setup: str | Path | IKSetup | None = None, output: str | Path | None = None,
                errors_output: str | Path | None = None, time_range: tuple[float, float] | None = None,
                options: SolverOptions | None = None, log=None) -> tuple[IKResult, dict]:
    """Solve OpenSim's IK problem and write OpenSim's outputs.

    Parameters
    ----------
    trial : a TRC (C3D) file or Trajectories (project frame, Z up; turned to the model's Y up);
        default: the setup's marker file
    model : an ``.osim`` file or OsimModel; default: the setup's model file
    setup : an IK setup (marker and coordinate tasks, time range); without one every model marker
        in the trial has weight 1 and the whole trial is solved
    output : the ``.mot`` to write (None: write nothing); errors_output: the marker-error ``.sto``
        (default: OpenSim's name beside ``output``)
    time_range : overrides the setup's

    Returns
    -------
    (IKResult, report dict with the marker RMS and max in mm, frames/s, coordinates outside ranges)
    """
    s = setup if isinstance(setup, IKSetup) or setup is None else read_ik_setup(setup)
    m = model if isinstance(model, OsimModel) else read_osim(model) if model is not None else None
    if m is None:
        if s is None or s.model_file is None:
            raise SpecificationError("give a model (.osim) or a setup that names one")
        m = read_osim(s.model_file)
    if trial is None:
        if s is None or s.marker_file is None:
            raise SpecificationError("give a trial or a setup that names a marker file")
        trial = s.marker_file
    data = marker_data_from_trajectories(trial) if isinstance(trial, Trajectories) else read_marker_data(trial)
    positions, times = data.positions, data.times
    keep = select_times(times, time_range or (s.time_range if s is not None else None))
    weights = dict(s.marker_weights) if s is not None else dict.fromkeys(data.names, 1.0)
    tasks = s.coordinate_tasks if s is not None else ()
    ik = OpenSimIK(m, weights, tasks, options=options, frames=len(keep), log=log)
    values = None
    if s is not None and s.coordinate_file is not None and any(t.value_type == "from_file" for t in tasks):
        values = coordinate_file_values(m, s.coordinate_file, times[keep])
    result = ik.solve(data.names, positions[keep], times[keep], values)
    if output is not None:
        write_motion(m, result, output)
        write_marker_errors(result, errors_output or errors_path_for(output))
    return result, report(m, result, ik)


def coordinate_file_values(model: OsimModel, path: str | Path, times: np.ndarray) -> dict[str, np.ndarray]:
    """A coordinate file's values (``.mot``/``.sto``; radians, metres) at ``times``, linearly
    interpolated, for coordinate tasks whose ``value_type`` is ``from_file``."""
    translational = [c.name for c in model.coordinates if c.motion_type != "rotational"]
    table = mot.read(path)
    present = [n for n in translational if n in table.names]
    table = mot.read(path, translations=present)
    return {n: np.interp(times, table.times, table.column(n)) for n in table.names}


def report(model: OsimModel, result: IKResult, ik: OpenSimIK) -> dict:
    """Figures of a solved trial (JSON-ready)."""
    lo = np.array([c.range[0] for c in model.coordinates])
    hi = np.array([c.range[1] for c in model.coordinates])
    clamped = np.array([c.clamped for c in model.coordinates])
    outside = ((result.q < lo - 1e-9) | (result.q > hi + 1e-9)) & clamped
    return {
        "model": model.name,
        "frames": len(result.times),
        "markers_used": list(result.marker_names),
        "marker_rms_mm": {"mean": float(np.mean(result.rms) * 1e3), "max": float(np.max(result.rms) * 1e3)},
        "marker_max_mm": float(np.max(result.max) * 1e3),
        "frames_per_second": result.frames_per_second,
        "iterations_mean": float(np.mean(result.iterations)),
        "compiled": bool(ik.compiled),
        "clamped_coordinates_outside_range": sorted({model.coordinates[j].name
                                                     for j in np.flatnonzero(outside.any(axis=0))}),
    }
