"""OpenSim's Scale setup run with this project (retarget.opensim.scale), against OpenSim's ScaleTool
on the same generic model, setup and static trial (OpenSim in a child process; slow)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from support.opensim_models import needs_opensim, run_opensim_script, shared_data

from mocap.osim import default_coordinates, marker_positions, parse_osim, read_osim
from mocap.osim.scaling import measurement_factor, scale_model
from mocap.osim.writer import scaled_osim_bytes
from retarget.opensim import OpenSimIK
from retarget.opensim.scale import _mean_positions, scale_opensim
from retarget.opensim.scale_setup import read_scale_setup

DATA = Path(__file__).resolve().parent / "data" / "opensim"

SCALE_SCRIPT = r"""
import json, sys, opensim as osim
osim.Logger.setLevelString("error")
osim.Logger.removeFileSink()
tool = osim.ScaleTool(sys.argv[1])
tool.getModelScaler().setOutputModelFileName(sys.argv[2])
tool.getModelScaler().setOutputScaleFileName(sys.argv[3])
tool.getMarkerPlacer().setOutputModelFileName(sys.argv[4])
print(json.dumps({"ok": bool(tool.run())}))
"""

OPEN_SCRIPT = r"""
import json, sys, opensim as osim
osim.Logger.setLevelString("error")
osim.Logger.removeFileSink()
model = osim.Model(sys.argv[1]); state = model.initSystem()
out = {m.getName(): m.getLocationInGround(state).to_numpy().tolist() for m in model.getMarkerSet()}
print(json.dumps(out))
"""


def test_scaling_multiplies_lengths():
    model = read_osim(DATA / "subject01_simbody.osim")
    q = default_coordinates(model)
    doubled = scale_model(model, {b: np.full(3, 2.0) for b in model.bodies})
    # the pelvis sits at ground's origin translation (a coordinate, not scaled); every other length doubles
    a = marker_positions(model, q) - marker_positions(model, q)[0]
    b = marker_positions(doubled, q) - marker_positions(doubled, q)[0]
    np.testing.assert_allclose(b, 2 * a, atol=1e-12)


def test_measurement_factor_is_the_mean_distance_ratio():
    model = {"a": np.zeros(3), "b": np.array([1.0, 0, 0]), "c": np.array([0, 2.0, 0])}
    trial = {"a": np.zeros(3), "b": np.array([1.2, 0, 0]), "c": np.array([0, 3.0, 0])}
    assert measurement_factor(model, trial, [("a", "b"), ("a", "c"), ("a", "zz")]) == pytest.approx((1.2 + 1.5) / 2)
    with pytest.raises(ValueError, match="no marker pair"):
        measurement_factor(model, trial, [("a", "zz")])


def test_written_model_reads_back_scaled(tmp_path):
    src = (DATA / "gait2354_simbody.osim").read_bytes()
    model = parse_osim(src)
    factors = {"femur_r": np.array([1.1, 1.2, 1.3]), "pelvis": np.array([0.9, 0.9, 0.9])}
    back = parse_osim(scaled_osim_bytes(src, factors))
    expected = scale_model(model, factors)
    q = default_coordinates(model)
    q[model.coordinate_index("knee_angle_r")] = -1.0
    from mocap.osim import body_origins

    np.testing.assert_allclose(body_origins(back, q), body_origins(expected, q), atol=1e-12)


def _copy_setup(tmp: Path, src: Path, names: list[str]) -> None:
    for n in names:
        shutil.copy(src / n, tmp / n)


@pytest.mark.slow
@needs_opensim
@pytest.mark.parametrize("trial", ["gait2354", "rajagopal"])
def test_scale_matches_opensims_scale_tool(trial, tmp_path):
    """Reads ../shared/data for the Rajagopal trial. Same factors as OpenSim's; OpenSim opens our
    model and puts its markers where we do; on the static trial our model's IK marker RMS is no worse
    than that of OpenSim's own result."""
    if trial == "gait2354":
        _copy_setup(tmp_path, DATA, ["subject01_Setup_Scale.xml", "gait2354_simbody.osim",
                                     "gait2354_Scale_MarkerSet.xml", "subject01_static.trc"])
        setup_path = tmp_path / "subject01_Setup_Scale.xml"
    else:
        data = shared_data()
        if data is None:
            pytest.skip("the shared data folder (../shared/data) is not on this machine")
        src = data / "opensim_more" / "rajagopal_run"
        (tmp_path / "Scale").mkdir()
        (tmp_path / "ExpData").mkdir()
        shutil.copy(src / "Rajagopal2016.osim", tmp_path / "generic_unscaled.osim")
        shutil.copy(src / "static_run.trc", tmp_path / "ExpData" / "static_run.trc")
        shutil.copy(src / "scale_setup_run.xml", tmp_path / "Scale" / "scale_setup_run.xml")
        setup_path = tmp_path / "Scale" / "scale_setup_run.xml"
    # OpenSim writes its outputs beside the setup (it prefixes the setup's folder to the names)
    theirs = setup_path.parent / "opensim_scaled.osim"
    out = run_opensim_script(SCALE_SCRIPT, str(setup_path), "opensim_scaled_only.osim", "opensim_scales.xml",
                             theirs.name)
    assert json.loads(out.splitlines()[-1])["ok"]

    ours = tmp_path / "ours_scaled.osim"
    result = scale_opensim(setup_path, output=ours)

    # the factors OpenSim applied
    applied = {}
    import xml.etree.ElementTree as ET

    for sc in ET.parse(setup_path.parent / "opensim_scales.xml").getroot().iter("Scale"):
        applied[sc.findtext("segment").strip()] = np.array(sc.findtext("scales").split(), dtype=float)
    for body, f in result.factors.items():
        np.testing.assert_allclose(f, applied[body], rtol=1e-5, err_msg=body)  # the file has 6 digits

    # OpenSim opens our file, and its markers are where our kinematics puts them
    located = json.loads(run_opensim_script(OPEN_SCRIPT, str(ours)).splitlines()[-1])
    model = read_osim(ours)
    mine = marker_positions(model, default_coordinates(model))
    for i, m in enumerate(model.markers):
        np.testing.assert_allclose(located[m.name], mine[i], atol=1e-6, err_msg=m.name)

    # IK of the static trial with both scaled models, the placer's tasks
    setup = read_scale_setup(setup_path)
    trial_pos = _mean_positions(setup.placer_marker_file or setup.marker_file, setup.placer_time_range)
    names = tuple(trial_pos)
    X = np.array([trial_pos[n] for n in names])[None]

    def rms(path: Path) -> float:
        ik = OpenSimIK(read_osim(path), setup.placer_weights, setup.placer_tasks)
        return float(ik.solve(names, X, np.zeros(1)).rms[0])

    assert rms(ours) <= rms(theirs) + 1e-7
