"""Same model, same setup, same accuracy: OpenSim's IK and this project's reach the same optimum.

The Rajagopal 2016 running trial's setup asks OpenSim for an accuracy of 1e-4, at which OpenSim stops
short of the optimum (its mean marker RMS over the trial: 14.53 mm against our 14.12 mm; poorly
observed coordinates such as forearm pronation then differ by up to 15°). Asked for 1e-7, OpenSim
reaches our optimum: this test solves a half-second of the trial with OpenSim (the ``opensim`` package,
in a child process: its bundled CasADi clashes with the project's) at the setup's accuracy and at 1e-7,
and with ``retarget.opensim.fit_opensim``, on the model OpenSim's ScaleTool makes from the trial's
Scale setup. Reads ``../shared/data/opensim_more`` (too large to copy; skipped when it is absent).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mocap.io import mot
from mocap.osim import read_osim
from mocap.osim.model import ROTATIONAL, TRANSLATIONAL
from retarget.opensim import fit_opensim

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data" / "opensim_more" / "rajagopal_run"
WINDOW = (1.0, 1.5)  # seconds of the running trial: 51 frames at 100 Hz, two foot strikes

pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(not SHARED.is_dir(), reason=f"{SHARED} (shared data) is not on this machine")]

SCALE = r"""
import json, sys, opensim as osim
osim.Logger.setLevelString("error"); osim.Logger.removeFileSink()
print(json.dumps({"ok": bool(osim.ScaleTool(sys.argv[1]).run())}))
"""
IK = r"""
import json, sys, opensim as osim
osim.Logger.setLevelString("error"); osim.Logger.removeFileSink()
setup, model, trc, start, end, out, accuracy = sys.argv[1:8]
tool = osim.InverseKinematicsTool(setup)
m = osim.Model(model); tool.setModel(m)
tool.setMarkerDataFileName(trc); tool.setStartTime(float(start)); tool.setEndTime(float(end))
tool.setResultsDir(out); tool.setOutputMotionFileName(out + "/opensim.mot"); tool.set_report_errors(True)
if accuracy != "setup":
    tool.set_accuracy(float(accuracy))
print(json.dumps({"ok": bool(tool.run())}))
"""


def _opensim(script: str, *args: str, cwd: Path) -> None:
    proc = subprocess.run([sys.executable, "-c", script, *args], capture_output=True, text=True, check=False, cwd=cwd)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("{")]
    if proc.returncode != 0 and "No module named 'opensim'" in proc.stderr:
        pytest.skip("the opensim package is not installed")
    assert proc.returncode == 0 and lines and json.loads(lines[-1])["ok"], proc.stderr[-3000:]


def _mean_marker_rms_mm(errors_sto: Path) -> float:
    lines = errors_sto.read_text().splitlines()
    end = next(i for i, ln in enumerate(lines) if ln.strip().lower() == "endheader")
    names = lines[end + 1].split()
    values = np.loadtxt(lines[end + 2:], ndmin=2)
    return float(np.mean(values[:, names.index("marker_error_RMS")]) * 1e3)


@pytest.fixture(scope="module")
def solved(tmp_path_factory):
    work = tmp_path_factory.mktemp("rajagopal")
    for sub in ("Scale", "ExpData", "setup", "tight"):
        (work / sub).mkdir()
    shutil.copy(SHARED / "Rajagopal2016.osim", work / "generic_unscaled.osim")  # the names the setup uses
    shutil.copy(SHARED / "static_run.trc", work / "ExpData" / "static_run.trc")
    shutil.copy(SHARED / "scale_setup_run.xml", work / "Scale" / "scale_setup_run.xml")
    _opensim(SCALE, str(work / "Scale" / "scale_setup_run.xml"), cwd=work)
    model = work / "Scale" / "subject_scaled_run.osim"
    trc, setup = SHARED / "motion_capture_run.trc", SHARED / "ik_setup_run.xml"
    for folder, accuracy in (("setup", "setup"), ("tight", "1e-07")):
        _opensim(IK, str(setup), str(model), str(trc), repr(WINDOW[0]), repr(WINDOW[1]), str(work / folder), accuracy,
                 cwd=work)
    result, report = fit_opensim(trc, model=model, setup=setup, time_range=WINDOW, output=work / "ours.mot")
    return work, read_osim(model), result


def test_at_equal_accuracy_every_coordinate_is_opensims(solved):
    work, model, result = solved
    types = [c.motion_type for c in model.coordinates]
    table = mot.read(work / "tight" / "opensim.mot",
                     translations=[c.name for c, t in zip(model.coordinates, types) if t != ROTATIONAL])
    assert table.n_frames == result.q.shape[0] == 51
    ref = np.column_stack([table.column(n) for n in model.coordinate_names])
    rms = np.sqrt(np.mean((result.q - ref) ** 2, axis=0))
    translational = np.array([t == TRANSLATIONAL for t in types])
    worst_deg = np.degrees(rms[~translational]).max()
    worst_mm = 1e3 * rms[translational].max()
    assert worst_deg <= 0.5 and worst_mm <= 0.5, (worst_deg, worst_mm)


def test_our_marker_rms_is_opensims_optimum_and_below_its_setup_accuracy(solved):
    work, _, result = solved
    ours = float(np.mean(result.rms)) * 1e3
    tight = _mean_marker_rms_mm(next((work / "tight").glob("*_ik_marker_errors.sto")))
    loose = _mean_marker_rms_mm(next((work / "setup").glob("*_ik_marker_errors.sto")))
    assert abs(ours - tight) <= 0.01, (ours, tight)
    assert ours <= loose + 1e-6, (ours, loose)
