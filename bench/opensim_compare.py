"""Our calibration + IK against OpenSim's IK on OpenSim's own gait2354 example (subject01), in one run.

Ours: ``retarget calibrate`` on ``subject01_static.trc`` with the built-in ``gait2354`` marker set,
then ``retarget.ik.MarkerIK`` on ``subject01_walk1.trc`` with the calibrated subject.
OpenSim: its InverseKinematicsTool with ``subject01_Setup_IK.xml`` and the scaled model its Scale tool
made from the same static trial (``subject01_simbody.osim``).

Both are scored the same way: per frame, the RMS distance over the 31 markers that OpenSim's IK uses
(its marker tasks with a nonzero weight), over OpenSim's time range 0.4–1.6 s (73 frames); then the
mean and the max over frames. Speed is frames per second of the per-frame solves on this machine.

OpenSim is installed from PyPI (``pip install opensim``) into its *own* virtual environment
(``--venv``, default ``~/.cache/mocap-retarget/opensim-venv``), never into the project's. If that is
not possible (no wheel for this platform, no network), OpenSim's figures are printed as the stated
reference (22.5 mm mean, 85.5 mm max marker error, about 161 frames/s on the development machine).

    python bench/opensim_compare.py [--venv DIR] [--no-opensim] [--json OUT.json]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data" / "opensim"
WINDOW = (0.4, 1.6)  # OpenSim's IK time range (subject01_Setup_IK.xml)

#: What OpenSim's IK does on this trial with its scaled model, as stated when it cannot be run here.
OPENSIM_REFERENCE = {"rms_mean_mm": 22.5, "marker_max_mm": 85.5, "frames_per_second": 161.0,
                     "source": "stated reference (OpenSim not run)"}

#: Run inside OpenSim's venv: the IK tool as OpenSim users run it (RMS and max from its marker-error
#: report, wall time of tool.run()), then the same problem frame by frame through the solver to time
#: the per-frame solves alone.
OPENSIM_SCRIPT = r'''
import json, os, shutil, sys, time, xml.etree.ElementTree as ET
import opensim as osim
osim.Logger.setLevelString("warn")
data, out = sys.argv[1], sys.argv[2]
for f in ("subject01_simbody.osim", "subject01_walk1.trc", "subject01_Setup_IK.xml"):
    shutil.copy(os.path.join(data, f), out)
os.chdir(out)
tool = osim.InverseKinematicsTool("subject01_Setup_IK.xml")
tool_model = osim.Model("subject01_simbody.osim")  # the tool keeps a pointer: keep the model alive
tool.setModel(tool_model)
tool.setResultsDir(".")
tool.set_report_errors(True)
tool.setOutputMotionFileName("ik.mot")
t0 = time.perf_counter()
ok = tool.run()
tool_seconds = time.perf_counter() - t0
rows = [l.split() for l in open("subject01_ik_marker_errors.sto").read().split("endheader")[1].splitlines()[2:]
        if l.strip()]
rms = [float(r[2]) for r in rows]
mx = [float(r[3]) for r in rows]
# the per-frame solves alone
root = ET.parse("subject01_Setup_IK.xml").getroot()
model = osim.Model("subject01_simbody.osim")
state = model.initSystem()
weights = osim.SetMarkerWeights()
for t in root.iter("IKMarkerTask"):
    if t.findtext("apply").strip() == "true" and float(t.findtext("weight")) > 0:
        weights.cloneAndAppend(osim.MarkerWeight(t.get("name"), float(t.findtext("weight"))))
mref = osim.MarkersReference("subject01_walk1.trc", weights)
crefs = osim.SimTKArrayCoordinateReference()
for t in root.iter("IKCoordinateTask"):
    if t.findtext("apply").strip() == "true":
        c = osim.CoordinateReference(t.get("name"), osim.Constant(float(t.findtext("value") or 0)))
        c.setWeight(float(t.findtext("weight")))
        crefs.push_back(c)
solver = osim.InverseKinematicsSolver(model, mref, crefs, float(root.findtext(".//constraint_weight")))
solver.setAccuracy(float(root.findtext(".//accuracy")))
lo, hi = (float(v) for v in root.findtext(".//time_range").split())
times = [float(l.split("\t")[1]) for l in open("subject01_walk1.trc").read().splitlines()[6:] if l.count("\t") > 2]
times = [t for t in times if lo - 1e-9 <= t <= hi + 1e-9]
state.setTime(times[0])
solver.assemble(state)
t0 = time.perf_counter()
for t in times:
    state.setTime(t)
    solver.track(state)
solve_seconds = time.perf_counter() - t0
print(json.dumps({"ok": bool(ok), "frames": len(rms), "rms_mean_mm": 1e3 * sum(rms) / len(rms),
                  "rms_max_mm": 1e3 * max(rms), "marker_max_mm": 1e3 * max(mx), "tool_seconds": tool_seconds,
                  "solve_seconds": solve_seconds, "solve_frames": len(times),
                  "frames_per_second": len(times) / solve_seconds, "version": osim.__version__,
                  "source": "OpenSim " + osim.__version__ + ", run now"}))
'''


def default_venv() -> Path:
    base = os.environ.get("XDG_CACHE_HOME")
    return (Path(base) if base else Path.home() / ".cache") / "mocap-retarget" / "opensim-venv"


def opensim_python(venv: Path, log) -> Path | None:
    """The python of a venv that has ``opensim``, creating the venv and installing it if needed."""
    py = venv / "bin" / "python"
    if py.exists() and subprocess.run([py, "-c", "import opensim"], capture_output=True, check=False).returncode == 0:
        return py
    log(f"installing opensim from PyPI into its own venv {venv} (once; ~70 MB)")
    try:
        if not py.exists():
            subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, capture_output=True)
        proc = subprocess.run([py, "-m", "pip", "install", "-q", "opensim"], capture_output=True, text=True,
                              check=False)
        if proc.returncode != 0:
            log(f"pip install opensim failed: {proc.stderr.strip().splitlines()[-1:] or proc.returncode}")
            return None
        if subprocess.run([py, "-c", "import opensim"], capture_output=True, check=False).returncode != 0:
            log("opensim installed but does not import")
            return None
    except (OSError, subprocess.CalledProcessError) as exc:
        log(f"could not make the OpenSim venv: {exc}")
        return None
    return py


def run_opensim(py: Path, log) -> dict | None:
    with tempfile.TemporaryDirectory() as tmp:
        script = Path(tmp) / "opensim_ik.py"
        script.write_text(OPENSIM_SCRIPT)
        proc = subprocess.run([py, str(script), str(DATA), tmp], capture_output=True, text=True, check=False)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("{")]
    if proc.returncode != 0 or not lines:
        log(f"OpenSim's IK failed: {proc.stderr.strip()[-500:]}")
        return None
    return json.loads(lines[-1])


def ik_tasks() -> list[str]:
    root = ET.parse(DATA / "subject01_Setup_IK.xml").getroot()
    return [t.get("name") for t in root.iter("IKMarkerTask")
            if t.findtext("apply").strip() == "true" and float(t.findtext("weight")) > 0]


def run_ours(log) -> dict:
    from mocap.io import load
    from mocap.markersets import placement_sigma
    from retarget.calibration import CalibrationOptions, calibrate
    from retarget.calibration.posture import rig_reference_posture
    from retarget.ik import MarkerIK
    from retarget.pipeline.resolve import load_template

    static = load(DATA / "subject01_static.trc")
    walk = load(DATA / "subject01_walk1.trc")
    rig, markers = load_template("human", "gait2354")
    posture = rig_reference_posture(rig.meta)  # what `retarget calibrate` assumes by default
    t0 = time.perf_counter()
    result = calibrate(static, markers, options=CalibrationOptions(offset_prior=placement_sigma("gait2354"),
                                                                   reference_posture=posture))
    calib_seconds = time.perf_counter() - t0
    ik = MarkerIK(result.marker_set, log=log)  # built (and compiled, once per structure) outside the timing
    window = (walk.times >= WINDOW[0] - 1e-9) & (walk.times <= WINDOW[1] + 1e-9)
    sub = walk.frames(slice(int(np.argmax(window)), int(np.argmax(window)) + int(window.sum())))
    fit_window = ik.solve(sub)
    fit_all = ik.solve(walk)
    tasks = ik_tasks()
    cols = [fit_all.marker_names.index(n) for n in tasks]
    rms = np.sqrt(np.nanmean(fit_all.residuals[:, cols] ** 2, axis=1))[window]
    rms_w = np.sqrt(np.nanmean(fit_window.residuals[:, cols] ** 2, axis=1))
    return {"rms_mean_mm": 1e3 * float(rms.mean()), "rms_max_mm": 1e3 * float(rms.max()),
            "marker_max_mm": 1e3 * float(np.nanmax(fit_all.residuals[window][:, cols])),
            "rms_mean_window_only_mm": 1e3 * float(rms_w.mean()),
            "frames_per_second": fit_window.n_frames / fit_window.seconds,
            "frames_per_second_whole_trial": fit_all.frames_per_second,
            "calibration_seconds": calib_seconds, "calibration_rms_mm": result.report["residuals"]["rms_mm"],
            "markers": len(tasks), "frames": int(window.sum()), "compiled": ik.solver_info.get("compiled")}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--venv", type=Path, default=default_venv(), help="OpenSim's own virtual environment")
    ap.add_argument("--no-opensim", action="store_true", help="do not install or run OpenSim")
    ap.add_argument("--json", type=Path, help="also write the figures as JSON")
    args = ap.parse_args(argv)

    def log(msg: str) -> None:
        print(f"[opensim_compare] {msg}", file=sys.stderr, flush=True)

    ours = run_ours(log)
    theirs = None
    if not args.no_opensim:
        py = opensim_python(args.venv, log)
        theirs = run_opensim(py, log) if py is not None else None
    if theirs is None:
        theirs = dict(OPENSIM_REFERENCE)
        theirs["rms_max_mm"] = None
        log("OpenSim could not be run here: its figures below are the stated reference, not a measurement")
    print(f"subject01 walk, {ours['markers']} markers of OpenSim's IK, {WINDOW[0]}–{WINDOW[1]} s "
          f"({ours['frames']} frames)")
    print(f"{'':28s}{'ours (calibrate + retarget.ik)':>32s}{'OpenSim IK (Scale tool model)':>32s}")

    def row(label, a, b, fmt):
        fa = "—" if a is None else fmt.format(a)
        fb = "—" if b is None else fmt.format(b)
        print(f"{label:28s}{fa:>32s}{fb:>32s}")

    row("per-frame RMS, mean (mm)", ours["rms_mean_mm"], theirs.get("rms_mean_mm"), "{:.1f}")
    row("per-frame RMS, max (mm)", ours["rms_max_mm"], theirs.get("rms_max_mm"), "{:.1f}")
    row("largest marker error (mm)", ours["marker_max_mm"], theirs.get("marker_max_mm"), "{:.1f}")
    row("frames / s (per-frame solves)", ours["frames_per_second"], theirs.get("frames_per_second"), "{:.0f}")
    print(f"ours: calibration {ours['calibration_seconds']:.1f} s "
          f"(static residual {ours['calibration_rms_mm']:.1f} mm); "
          f"whole walk {ours['frames_per_second_whole_trial']:.0f} frames/s; IK compiled: {ours['compiled']}")
    print(f"OpenSim: {theirs.get('source')}"
          + (f"; InverseKinematicsTool.run() {theirs['tool_seconds']:.2f} s for {theirs['frames']} frames"
             if "tool_seconds" in theirs else ""))
    if args.json:
        args.json.write_text(json.dumps({"ours": ours, "opensim": theirs}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
