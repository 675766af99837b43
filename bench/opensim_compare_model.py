"""OpenSim's InverseKinematicsTool and ours on the same model, setup and trial, side by side in one run.

For each trial both solve the IK problem of the trial's OpenSim setup (its marker and coordinate
tasks and weights, time range, locked and clamped coordinates) on the same ``.osim`` model:
OpenSim through the ``opensim`` package (``InverseKinematicsTool.run()``, in a child process because
its bundled CasADi clashes with the project's), ours through
:func:`retarget.opensim.fit_opensim`. Reported per trial: the mean (and max) over frames of the
per-frame marker RMS of each (OpenSim's from its ``_ik_marker_errors.sto``, and recomputed with our
forward kinematics from its ``.mot`` as a check that both solve the same problem), the RMS
difference of every coordinate from OpenSim's ``.mot`` (degrees, or mm for translations; the worst
coordinate and the mean; coupled coordinates in mrad), entries of clamped coordinates outside their
ranges, and frames per
second: OpenSim's tool run against our per-frame solves, and OpenSim's model loading and tool run
against our whole call (reading the model and the trial, building — the compiled library cached —
solving and writing).

Trials: gait2354 subject01 walk (``../shared/data/opensim``), the three gait2392 subject01 free
walks and the Rajagopal 2016 running trial (``../shared/data/opensim_more``; its scaled model is made
first by OpenSim's ScaleTool from the generic model and ``scale_setup_run.xml``, as the setup expects).
Where a setup's ``accuracy`` is looser than ``--tight`` (Rajagopal's 1e-4), OpenSim stops short of
the optimum; it is run a second time at ``--tight`` to compare the optimum itself.
The setups' time ranges are clipped to the frames the trials hold (the generic gait2392 setup's
0.5–4 s misses walks 02 and 03 entirely: those are solved whole).

Then the Scale tools on gait2354's and Rajagopal's Scale setups: the factors against OpenSim's, and
the static trial's IK marker RMS (the marker placer's tasks; our solver) with each tool's scaled model.

    python bench/opensim_compare_model.py [--trials gait2354,gait2392,rajagopal] [--no-scaling] [--json OUT.json]
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mocap.io import mot
from mocap.osim import marker_positions, read_osim
from mocap.osim.marker_data import read_marker_data
from retarget.opensim import SolverOptions, fit_opensim, read_ik_setup, select_times

#: ../shared/data beside the repository (or beside the folder of its worktrees)
DATA = next((b / "shared" / "data" for b in (ROOT.parent, ROOT.parent.parent) if (b / "shared" / "data").is_dir()),
            ROOT.parent / "shared" / "data")


@dataclass(frozen=True)
class Trial:
    name: str
    model: Path | None  # None: made by OpenSim's ScaleTool (Rajagopal)
    setup: Path
    trc: Path


def trials(data: Path) -> dict[str, list[Trial]]:
    o, m = data / "opensim", data / "opensim_more"
    g2392 = m / "subject01_gait2392"
    return {
        "gait2354": [Trial("gait2354 subject01 walk1", o / "subject01_simbody.osim", o / "subject01_Setup_IK.xml",
                           o / "subject01_walk1.trc")],
        "gait2392": [Trial(f"gait2392 subject01 walk_free_0{k}", g2392 / "subject01_gait2392_scaled.osim",
                           g2392 / "subject01_Setup_IK_generic.xml", g2392 / f"walk_free_0{k}.trc") for k in (1, 2, 3)],
        "rajagopal": [Trial("Rajagopal2016 run", None, m / "rajagopal_run" / "ik_setup_run.xml",
                            m / "rajagopal_run" / "motion_capture_run.trc")],
    }


#: OpenSim runs in a child process: the ``opensim`` wheel bundles its own CasADi, and the two CasADi
#: libraries cannot be loaded into one process (undefined symbols, whichever is imported first).
SCALE_SCRIPT = r"""
import json, sys, opensim as osim
osim.Logger.setLevelString("error")
osim.Logger.removeFileSink()  # no opensim.log in the working folder
ok = osim.ScaleTool(sys.argv[1]).run()
print(json.dumps({"ok": bool(ok)}))
"""

IK_SCRIPT = r"""
import json, sys, time, opensim as osim
osim.Logger.setLevelString("error")
osim.Logger.removeFileSink()  # no opensim.log in the working folder
setup, model, trc, start, end, out, accuracy = sys.argv[1:8]
t_load = time.perf_counter()
tool = osim.InverseKinematicsTool(setup)
osim_model = osim.Model(model)  # the tool keeps a pointer: keep the model alive
tool.setModel(osim_model)
tool.setMarkerDataFileName(trc)
tool.setStartTime(float(start))
tool.setEndTime(float(end))
tool.setResultsDir(out)
tool.setOutputMotionFileName(out + "/opensim_ik.mot")
tool.set_report_errors(True)
if accuracy != "setup":
    tool.set_accuracy(float(accuracy))
t0 = time.perf_counter()
ok = tool.run()
t1 = time.perf_counter()
print(json.dumps({"ok": bool(ok), "seconds": t1 - t0, "seconds_with_loading": t1 - t_load}))
"""


def run_script(script: str, *args: str) -> dict:
    proc = subprocess.run([sys.executable, "-c", script, *args], capture_output=True, text=True, check=False,
                          cwd=tempfile.gettempdir())  # importing opensim creates opensim.log in the cwd
    lines = [line for line in proc.stdout.splitlines() if line.startswith("{")]
    if proc.returncode != 0 or not lines:
        raise RuntimeError(f"OpenSim failed: {proc.stderr.strip()[-2000:]}")
    return json.loads(lines[-1])


SCALE_COMPARE_SCRIPT = r"""
import json, sys, time, opensim as osim
osim.Logger.setLevelString("error")
osim.Logger.removeFileSink()
tool = osim.ScaleTool(sys.argv[1])
tool.getModelScaler().setOutputScaleFileName("opensim_scales.xml")
tool.getMarkerPlacer().setOutputModelFileName("opensim_scaled.osim")
t0 = time.perf_counter()
ok = tool.run()
print(json.dumps({"ok": bool(ok), "seconds": time.perf_counter() - t0}))
"""


def opensim_importable() -> bool:
    proc = subprocess.run([sys.executable, "-c", "import opensim"], capture_output=True, check=False,
                          cwd=tempfile.gettempdir())
    return proc.returncode == 0


def rajagopal_scaled(data: Path, work: Path) -> Path:
    """OpenSim's ScaleTool on the generic Rajagopal model with the trial's Scale setup, in the folder
    layout the setups name (``../generic_unscaled.osim``, ``../ExpData/``)."""
    src = data / "opensim_more" / "rajagopal_run"
    for sub in ("Scale", "ExpData"):
        (work / sub).mkdir(parents=True, exist_ok=True)
    shutil.copy(src / "Rajagopal2016.osim", work / "generic_unscaled.osim")
    shutil.copy(src / "static_run.trc", work / "ExpData" / "static_run.trc")
    shutil.copy(src / "scale_setup_run.xml", work / "Scale" / "scale_setup_run.xml")
    if not run_script(SCALE_SCRIPT, str(work / "Scale" / "scale_setup_run.xml"))["ok"]:
        raise RuntimeError("OpenSim's ScaleTool failed on scale_setup_run.xml")
    return work / "Scale" / "subject_scaled_run.osim"


def run_opensim(model: Path, setup: Path, trc: Path, time_range: tuple[float, float], out: Path,
                accuracy: float | None = None) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    res = run_script(IK_SCRIPT, str(setup), str(model), str(trc), repr(time_range[0]), repr(time_range[1]), str(out),
                     "setup" if accuracy is None else repr(accuracy))
    if not res["ok"]:
        raise RuntimeError(f"OpenSim's IK failed on {trc.name}")
    errors = sorted(out.glob("*_ik_marker_errors.sto"))
    return {"mot": out / "opensim_ik.mot", "errors": errors[0], "seconds": res["seconds"],
            "seconds_with_loading": res["seconds_with_loading"]}


def scale_setups(data: Path, work: Path) -> list[tuple[str, Path, tuple[Path, Path]]]:
    """The two Scale setups, copied with their files into the folder layouts they name."""
    g = work / "scale_gait2354"
    g.mkdir(parents=True, exist_ok=True)
    for n in ("subject01_Setup_Scale.xml", "gait2354_simbody.osim", "gait2354_Scale_MarkerSet.xml",
              "subject01_static.trc"):
        shutil.copy(data / "opensim" / n, g / n)
    r = work / "scale_rajagopal"
    src = data / "opensim_more" / "rajagopal_run"
    for sub in ("Scale", "ExpData"):
        (r / sub).mkdir(parents=True, exist_ok=True)
    shutil.copy(src / "Rajagopal2016.osim", r / "generic_unscaled.osim")
    shutil.copy(src / "static_run.trc", r / "ExpData" / "static_run.trc")
    shutil.copy(src / "scale_setup_run.xml", r / "Scale" / "scale_setup_run.xml")
    m = data / "opensim_more" / "rajagopal_run"
    return [("gait2354 subject01 static", g / "subject01_Setup_Scale.xml",
             (data / "opensim" / "subject01_walk1.trc", data / "opensim" / "subject01_Setup_IK.xml")),
            ("Rajagopal2016 run static", r / "Scale" / "scale_setup_run.xml",
             (m / "motion_capture_run.trc", m / "ik_setup_run.xml"))]


def compare_scaling(name: str, setup_path: Path, motion: tuple[Path, Path]) -> dict:
    """OpenSim's ScaleTool and ours on one Scale setup: the factors, the static trial's IK marker RMS
    with each scaled model (the marker placer's tasks), and the motion trial's mean marker RMS with
    each (its IK setup) — our solver for all, so only the models differ."""
    import xml.etree.ElementTree as ET

    from retarget.opensim import OpenSimIK, read_scale_setup, scale_opensim
    from retarget.opensim.scale import _mean_positions

    res = run_script(SCALE_COMPARE_SCRIPT, str(setup_path))
    folder = setup_path.parent
    t0 = time.perf_counter()
    ours = scale_opensim(setup_path, output=folder / "ours_scaled.osim")
    seconds = time.perf_counter() - t0
    applied = {sc.findtext("segment").strip(): np.array(sc.findtext("scales").split(), dtype=float)
               for sc in ET.parse(folder / "opensim_scales.xml").getroot().iter("Scale")}
    rel = max(float(np.max(np.abs(f / applied[b] - 1))) for b, f in ours.factors.items())
    setup = read_scale_setup(setup_path)
    trial = _mean_positions(setup.placer_marker_file or setup.marker_file, setup.placer_time_range)
    names = tuple(trial)
    X = np.array([trial[n] for n in names])[None]

    def static_rms(path: Path) -> float:
        ik = OpenSimIK(read_osim(path), setup.placer_weights, setup.placer_tasks)
        return float(ik.solve(names, X, np.zeros(1)).rms[0]) * 1e3

    walk = {}
    for key, path in (("opensim_model", folder / "opensim_scaled.osim"), ("our_model", folder / "ours_scaled.osim")):
        result, _ = fit_opensim(motion[0], model=path, setup=motion[1])
        walk[key] = float(np.mean(result.rms)) * 1e3
    return {"trial": name, "bodies_scaled": len(ours.factors), "factor_max_relative_difference": rel,
            "motion_marker_rms_mean_mm": walk, "motion": motion[0].name,
            "static_marker_rms_mm": {"opensim_model": static_rms(folder / "opensim_scaled.osim"),
                                     "our_model": static_rms(folder / "ours_scaled.osim")},
            "seconds": {"opensim": res["seconds"], "ours": seconds}}


def _sto_columns(path: Path) -> dict[str, np.ndarray]:
    lines = path.read_text().splitlines()
    end = next(i for i, line in enumerate(lines) if line.strip().lower() == "endheader")
    names = lines[end + 1].split()
    values = np.loadtxt(lines[end + 2:], ndmin=2)
    return {n: values[:, i] for i, n in enumerate(names)}


def coordinate_differences(model, q: np.ndarray, mot_path: Path) -> np.ndarray:
    """RMS over frames of ``q`` minus the ``.mot``'s coordinates, per coordinate: degrees, or mm for
    translations (coupled coordinates, which OpenSim writes in radians, in milliradians)."""
    rotational = model.is_rotational
    table = mot.read(mot_path, translations=[c.name for c, r in zip(model.coordinates, rotational) if not r])
    if table.n_frames != q.shape[0]:
        raise RuntimeError(f"{mot_path.name}: {table.n_frames} frames, ours {q.shape[0]}")
    q_ref = np.column_stack([table.column(n) for n in model.coordinate_names])
    return np.sqrt(np.mean((q - q_ref) ** 2, axis=0)) * np.where(rotational, np.degrees(1.0), 1e3)


def compare(trial: Trial, model_path: Path, work: Path, tight: float | None = None) -> dict:
    setup = read_ik_setup(trial.setup)
    model = read_osim(model_path)
    data = read_marker_data(trial.trc)
    lo, hi = setup.time_range or (data.times[0], data.times[-1])
    time_range = (max(lo, float(data.times[0])), min(hi, float(data.times[-1])))
    if time_range[0] > time_range[1]:  # the generic setup's range misses this trial: take all of it
        time_range = (float(data.times[0]), float(data.times[-1]))
    frames = select_times(data.times, time_range)

    out = work / trial.trc.stem
    out.mkdir(parents=True, exist_ok=True)
    os_run = run_opensim(model_path, trial.setup, trial.trc, time_range, out)

    compiled = SolverOptions(compile=True)  # the compiled library (a short trial alone would use the VM)
    fit_opensim(trial.trc, model=model, setup=setup, time_range=time_range, options=compiled)  # compile once
    t0 = time.perf_counter()
    result, rep = fit_opensim(trial.trc, model=model_path, setup=trial.setup, time_range=time_range,
                              output=out / "ours_ik.mot", options=compiled)
    wall = time.perf_counter() - t0

    rotational = model.is_rotational
    os_mot = mot.read(os_run["mot"], translations=[c.name for c, r in zip(model.coordinates, rotational) if not r])
    if os_mot.n_frames != len(result.times) or np.max(np.abs(os_mot.times - result.times)) > 1e-3:
        raise RuntimeError(f"{trial.name}: OpenSim solved {os_mot.n_frames} frames, we solved {len(result.times)}")
    q_os = np.column_stack([os_mot.column(n) for n in model.coordinate_names])
    diff_rms = coordinate_differences(model, result.q, os_run["mot"])
    os_err = _sto_columns(os_run["errors"])
    # OpenSim's solution scored with our forward kinematics, on the markers and frames we score
    used = [model.marker_names.index(n) for n in result.marker_names]
    pos = data.positions[frames][:, [data.names.index(n) for n in result.marker_names]]
    e_os = np.linalg.norm(marker_positions(model, q_os)[:, used] - pos, axis=-1)
    rms_os_ours_fk = np.sqrt(np.nanmean(e_os ** 2, axis=1))

    rng = np.array([c.range for c in model.coordinates])
    clamped = np.array([c.clamped for c in model.coordinates])

    def outside(q: np.ndarray) -> int:
        return int(np.sum(((q < rng[:, 0] - 1e-9) | (q > rng[:, 1] + 1e-9)) & clamped))

    worst = int(np.argmax(diff_rms))
    n = len(result.times)
    tight_row = None
    if tight is not None and setup.accuracy > tight:
        # the setup's accuracy lets OpenSim stop short of the optimum: solve again, to the same optimum
        os_tight = run_opensim(model_path, trial.setup, trial.trc, time_range, out / "tight", accuracy=tight)
        d = coordinate_differences(model, result.q, os_tight["mot"])
        tight_err = _sto_columns(os_tight["errors"])
        j = int(np.argmax(d))
        tight_row = {"accuracy": tight, "marker_rms_mean_mm": float(np.mean(tight_err["marker_error_RMS"]) * 1e3),
                     "frames_per_second": n / os_tight["seconds"], "worst": model.coordinate_names[j],
                     "worst_value": float(d[j]), "mean": float(np.mean(d)),
                     "above_0.5": [model.coordinate_names[k] for k in np.flatnonzero(d > 0.5)]}
    return {
        "trial": trial.name, "frames": n, "markers": len(result.marker_names), "time_range": time_range,
        "opensim": {"marker_rms_mean_mm": float(np.mean(os_err["marker_error_RMS"]) * 1e3),
                    "marker_rms_max_mm": float(np.max(os_err["marker_error_RMS"]) * 1e3),
                    "marker_rms_mean_mm_our_fk": float(np.mean(rms_os_ours_fk) * 1e3),
                    "outside_range": outside(q_os), "seconds": os_run["seconds"],
                    "frames_per_second": n / os_run["seconds"],
                    "wall_frames_per_second": n / os_run["seconds_with_loading"]},
        "ours": {"marker_rms_mean_mm": float(np.mean(result.rms) * 1e3),
                 "marker_rms_max_mm": float(np.max(result.rms) * 1e3),
                 "outside_range": outside(result.q), "solve_seconds": result.seconds,
                 "frames_per_second": result.frames_per_second, "wall_frames_per_second": n / wall,
                 "iterations_mean": float(np.mean(result.iterations)), "compiled": rep["compiled"]},
        "setup_accuracy": setup.accuracy,
        "opensim_tight": tight_row,
        "coordinate_rms_difference": {
            "worst": model.coordinate_names[worst], "worst_value": float(diff_rms[worst]),
            "worst_unit": ("deg" if rotational[worst] else
                           "mrad" if model.coordinates[worst].motion_type == "coupled" else "mm"),
            "mean": float(np.mean(diff_rms)),
            "above_0.5": [model.coordinate_names[j] for j in np.flatnonzero(diff_rms > 0.5)],
            "per_coordinate": {c: float(v) for c, v in zip(model.coordinate_names, diff_rms)}},
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=DATA)
    ap.add_argument("--trials", default="gait2354,gait2392,rajagopal")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--no-scaling", action="store_true", help="skip the comparison of the Scale tools")
    ap.add_argument("--tight", type=float, default=1e-7,
                    help="where a setup's accuracy is looser, run OpenSim again at this accuracy (0: never)")
    args = ap.parse_args(argv)
    if not opensim_importable():
        print("the opensim package is not importable: pip install opensim")
        return 2
    table = trials(args.data)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        for key in args.trials.split(","):
            for trial in table[key]:
                model = trial.model or rajagopal_scaled(args.data, work / "rajagopal")
                row = compare(trial, model, work, args.tight or None)
                rows.append(row)
                o, u, d = row["opensim"], row["ours"], row["coordinate_rms_difference"]
                print(f"{row['trial']}: {row['frames']} frames ({row['time_range'][0]:.3f}–{row['time_range'][1]:.3f} s), "
                      f"{row['markers']} markers\n"
                      f"  marker RMS mean (max) mm: OpenSim {o['marker_rms_mean_mm']:.3f} ({o['marker_rms_max_mm']:.3f})"
                      f" [our FK on its .mot: {o['marker_rms_mean_mm_our_fk']:.3f}], "
                      f"ours {u['marker_rms_mean_mm']:.3f} ({u['marker_rms_max_mm']:.3f})\n"
                      f"  coordinates vs OpenSim's .mot: worst {d['worst']} {d['worst_value']:.3f} {d['worst_unit']} "
                      f"RMS, mean {d['mean']:.3f}; above 0.5: {d['above_0.5'] or 'none'}\n"
                      f"  clamped coordinates outside range (entries): OpenSim {o['outside_range']}, "
                      f"ours {u['outside_range']}\n"
                      f"  frames/s: OpenSim {o['frames_per_second']:.1f}, ours {u['frames_per_second']:.0f} "
                      f"(solve; {u['frames_per_second'] / o['frames_per_second']:.0f}x), "
                      f"{u['wall_frames_per_second']:.0f} (whole call: reading the model and trial, writing; "
                      f"{u['wall_frames_per_second'] / o['wall_frames_per_second']:.0f}x OpenSim's "
                      f"{o['wall_frames_per_second']:.1f} with its model loading), "
                      f"{u['iterations_mean']:.1f} iterations/frame", flush=True)
                if row["opensim_tight"]:
                    t = row["opensim_tight"]
                    print(f"  OpenSim again at accuracy {t['accuracy']:g} (the setup says {row['setup_accuracy']:g}): "
                          f"marker RMS mean {t['marker_rms_mean_mm']:.3f} mm, {t['frames_per_second']:.1f} frames/s; "
                          f"coordinates vs ours: worst {t['worst']} {t['worst_value']:.3f}, mean {t['mean']:.3f}; "
                          f"above 0.5: {t['above_0.5'] or 'none'}", flush=True)
        if not args.no_scaling:
            for name, setup_path, motion in scale_setups(args.data, work):
                row = compare_scaling(name, setup_path, motion)
                rows.append(row)
                r = row["static_marker_rms_mm"]
                print(f"{name} (scaling): {row['bodies_scaled']} bodies, factors within "
                      f"{row['factor_max_relative_difference']:.1e} (relative) of OpenSim's; static-trial IK marker "
                      f"RMS with OpenSim's scaled model {r['opensim_model']:.3f} mm, with ours {r['our_model']:.3f} mm; "
                      f"{row['seconds']['opensim']:.2f} s vs {row['seconds']['ours']:.2f} s; {row['motion']} mean "
                      f"marker RMS with OpenSim's model {row['motion_marker_rms_mean_mm']['opensim_model']:.3f} mm, "
                      f"with ours {row['motion_marker_rms_mean_mm']['our_model']:.3f} mm", flush=True)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
