"""Reading .osim models (mocap.osim) and their forward kinematics, checked against OpenSim itself.

The OpenSim comparisons run OpenSim (the ``opensim`` package) in a child process: its bundled CasADi
cannot share a process with the project's. They are slow tests; the ones on the shared data folder
read ``../shared/data`` relative to the repository (or its main checkout).
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from support.opensim_models import all_joints_model, needs_opensim, shared_data

from mocap.errors import FormatError
from mocap.osim import (
    apply_couplers,
    body_origins,
    body_transforms,
    default_coordinates,
    marker_positions,
    parse_osim,
    read_osim,
)

DATA = Path(__file__).resolve().parent / "data" / "opensim"


#: Run in a child process with OpenSim: set every coordinate (unlocked) to each pose of poses.npy,
#: report body transforms, marker positions and motion types.
FK_SCRIPT = r"""
import json, sys, numpy as np, opensim as osim
osim.Logger.setLevelString("error")
osim.Logger.removeFileSink()  # no opensim.log in the working folder
model = osim.Model(sys.argv[1]); state = model.initSystem()
names = json.loads(sys.argv[3]); poses = np.load(sys.argv[2])
cs = model.getCoordinateSet()
bodies = [model.getBodySet().get(i).getName() for i in range(model.getBodySet().getSize())]
markers = [model.getMarkerSet().get(i).getName() for i in range(model.getMarkerSet().getSize())]
out = {"bodies": bodies, "markers": markers, "T": [], "M": [],
       "motion": {cs.get(i).getName(): int(cs.get(i).getMotionType()) for i in range(cs.getSize())}}
for q in poses:
    for n, v in zip(names, q):
        c = cs.get(n); c.setLocked(state, False); c.setValue(state, float(v), False)
    model.realizePosition(state)
    T = []
    for b in bodies:
        X = model.getBodySet().get(b).getTransformInGround(state)
        T.append([[X.R().get(i, j) for j in range(3)] + [X.p().get(i)] for i in range(3)])
    out["T"].append(T)
    out["M"].append([model.getMarkerSet().get(m).getLocationInGround(state).to_numpy().tolist() for m in markers])
print(json.dumps(out))
"""


def opensim_fk(path: Path, names: list[str], poses: np.ndarray, tmp: Path) -> dict:
    np.save(tmp / "poses.npy", poses)
    proc = subprocess.run([sys.executable, "-c", FK_SCRIPT, str(path), str(tmp / "poses.npy"), json.dumps(names)],
                          capture_output=True, text=True, check=False, cwd=tmp)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads([line for line in proc.stdout.splitlines() if line.startswith("{")][-1])


def random_poses(model, n: int, rng: np.random.Generator) -> np.ndarray:
    lo = np.array([max(c.range[0], -3.0) for c in model.coordinates])
    hi = np.array([min(c.range[1], 3.0) for c in model.coordinates])
    return apply_couplers(model, rng.uniform(lo, hi, size=(n, len(lo))))


def check_against_opensim(path: Path, tmp: Path, n: int = 20) -> None:
    model = read_osim(path)
    poses = random_poses(model, n, np.random.default_rng(3))
    ref = opensim_fk(path, list(model.coordinate_names), poses, tmp)
    order = [model.bodies.index(b) for b in ref["bodies"]]
    T = body_transforms(model, poses)[:, order]
    T_ref = np.array(ref["T"])  # (F, B, 3, 4)
    np.testing.assert_allclose(T[..., :3, 3], T_ref[..., 3], atol=1e-6, rtol=0)  # body origins, metres
    np.testing.assert_allclose(T[..., :3, :3], T_ref[..., :3], atol=1e-6, rtol=0)
    if ref["markers"]:
        M = marker_positions(model, poses)
        morder = [model.marker_names.index(m) for m in ref["markers"]]
        np.testing.assert_allclose(M[:, morder], np.array(ref["M"]), atol=1e-6, rtol=0)
    names = {1: "rotational", 2: "translational", 3: "coupled"}
    assert {c.name: c.motion_type for c in model.coordinates} == {k: names[v] for k, v in ref["motion"].items()}


# --- fast tests ----------------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["subject01_simbody.osim", "gait2354_simbody.osim"])
def test_the_example_models_load(name):
    model = read_osim(DATA / name)
    assert model.bodies[0] == "ground" and len(model.bodies) == 13
    assert len(model.coordinates) == 23
    assert model.coordinate_names[:6] == ("pelvis_tilt", "pelvis_list", "pelvis_rotation", "pelvis_tx", "pelvis_ty",
                                          "pelvis_tz")
    knee = model.coordinates[model.coordinate_index("knee_angle_r")]
    assert knee.motion_type == "rotational"
    np.testing.assert_allclose(knee.range, [-2.0943951, 0.17453293])
    assert model.coordinates[model.coordinate_index("pelvis_tx")].motion_type == "translational"


def test_the_scaled_model_has_its_markers_and_the_knee_translates_with_its_angle():
    model = read_osim(DATA / "subject01_simbody.osim")
    assert len(model.markers) == 39
    q = default_coordinates(model)
    i = model.coordinate_index("knee_angle_r")
    tibia = model.bodies.index("tibia_r")
    femur = model.bodies.index("femur_r")
    lengths = []
    for angle in (0.0, -1.0, -2.0):
        q2 = q.copy()
        q2[i] = angle
        o = body_origins(model, q2)
        lengths.append(np.linalg.norm(o[tibia] - o[femur]))
    # the knee's spline translations move the tibia's origin relative to the femur's as the knee bends
    assert np.ptp(lengths) > 1e-3


def test_all_joint_types_load_and_every_frame_is_rigid():
    model = parse_osim(all_joints_model(np.random.default_rng(0)).encode(), source="all_joints.osim")
    assert [j.kind for j in model.joints][:3] == ["FreeJoint", "CustomJoint", "PinJoint"]
    assert len(model.couplers) == 1
    q = random_poses(model, 5, np.random.default_rng(1))
    T = body_transforms(model, q)
    R = T[..., :3, :3]
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)


def test_couplers_set_the_dependent_coordinate():
    model = parse_osim(all_joints_model(np.random.default_rng(0)).encode())
    q = apply_couplers(model, np.zeros(len(model.coordinates)))
    cc = model.couplers[0]
    assert q[model.coordinate_index(cc.dependent)] == pytest.approx(1.5 * 0.05)


def _edit(text: str, old: str, new: str) -> bytes:
    assert old in text
    return text.replace(old, new, 1).encode()


@pytest.mark.parametrize("old, new, message", [
    ("<PinJoint name='j3'>", "<EllipsoidJoint name='j3'>", "unsupported joint type <EllipsoidJoint>"),
    ("<SimmSpline name='function'>", "<GCVSpline name='function'>", "unsupported function <GCVSpline>"),
    ("<CoordinateCouplerConstraint name='cc'>", "<WeldConstraint name='cc'>", "unsupported constraint <WeldConstraint>"),
    ("<socket_child_frame>c</socket_child_frame>", "<socket_child_frame>nowhere</socket_child_frame>",
     "frame 'nowhere' not found"),
    ("<coordinates>j2_q0</coordinates>", "<coordinates>j2_q0 j2_q1</coordinates>", "a TransformAxis of 2 coordinates"),
])
def test_unsupported_elements_name_the_element_and_the_file(old, new, message):
    text = all_joints_model(np.random.default_rng(0))
    if "EllipsoidJoint" in new:
        text = text.replace("</PinJoint>", "</EllipsoidJoint>", 1)
    if "GCVSpline" in new:
        text = text.replace("</SimmSpline>", "</GCVSpline>", 1)
    if "WeldConstraint" in new:
        text = text.replace("</CoordinateCouplerConstraint>", "</WeldConstraint>")
    with pytest.raises(FormatError, match=re.escape(message)) as info:
        parse_osim(_edit(text, old, new), source="broken.osim")
    assert str(info.value).startswith("broken.osim, Model 'all_joints' /")


def test_not_an_osim_file():
    with pytest.raises(FormatError, match="no <Model> element"):
        parse_osim(b"<OpenSimDocument><ScaleTool/></OpenSimDocument>", source="x.osim")
    with pytest.raises(FormatError, match="not well-formed XML"):
        parse_osim(b"<OpenSimDocument><Model>", source="x.osim")


# --- against OpenSim ------------------------------------------------------------------------------

@pytest.mark.slow
@needs_opensim
def test_every_joint_type_and_function_matches_opensim(tmp_path):
    path = tmp_path / "all_joints.osim"
    path.write_text(all_joints_model(np.random.default_rng(5)))
    check_against_opensim(path, tmp_path)


@pytest.mark.slow
@needs_opensim
def test_example_model_matches_opensim(tmp_path):
    check_against_opensim(DATA / "subject01_simbody.osim", tmp_path)


@pytest.mark.slow
@needs_opensim
def test_every_shared_model_loads_and_matches_opensim(tmp_path):
    """Reads ../shared/data (every .osim there): 20 random poses within the ranges, 1e-6 m."""
    data = shared_data()
    if data is None:
        pytest.skip("the shared data folder (../shared/data) is not on this machine")
    paths = sorted(data.rglob("*.osim"))
    assert paths
    for path in paths:
        check_against_opensim(path, tmp_path)
