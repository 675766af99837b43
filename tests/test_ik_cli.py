"""``retarget fit`` end to end, the written files checked (not the solver's claims), marker-set files."""

from __future__ import annotations

import json

import numpy as np
import pytest
from support.ik_captures import capture, gait_q, human

import mocap.io as io
from mocap.errors import FormatError
from mocap.markers import Trajectories
from mocap.markersets.toml_file import read_marker_set_file
from retarget import metrics
from retarget.cli import main

RATE = 120.0



def q_from_written_bvh(motion, skeleton) -> np.ndarray:
    """Our DOF values recovered from a BVH written for ``skeleton`` (channels per joint in DOF order,
    negated where an axis points the other way, then zero channels up to three rotations; the root's
    position channels hold its whole translation, offset included)."""
    loaded = motion.skeleton
    q = np.empty((motion.n_frames, skeleton.n_dofs))
    A = np.empty((skeleton.n_joints, 3, 3))
    for j in range(skeleton.n_joints):
        p = skeleton.parents[j]
        A[j] = (A[p] if p >= 0 else np.eye(3)) @ skeleton.rest_rotations[j]
    for j, name in enumerate(skeleton.joint_names):
        ours = range(skeleton.dof_slice(j).start, skeleton.dof_slice(j).stop)
        sl = loaded.dof_slice(loaded.joint_index(name))
        theirs = range(sl.start, sl.stop)
        # hinges are written with three rotation channels: their own first, then zeros
        assert len(ours) <= len(theirs) and np.all(motion.q[:, sl.start + len(ours):sl.stop] == 0), name
        p = skeleton.parents[j]
        Ap = A[p] if p >= 0 else np.eye(3)
        for i, t in zip(ours, theirs):
            if skeleton.dof_is_rotation[i]:
                axis = A[j] @ skeleton.dof_axis[i]
                sign = float(np.dot(loaded.dof_axis[t], axis))
                q[:, i] = sign * motion.q[:, t]
            else:
                axis = Ap @ skeleton.dof_axis[i]
                sign = float(np.dot(loaded.dof_axis[t], axis))
                q[:, i] = sign * motion.q[:, t] - np.dot(Ap @ skeleton.offsets[j], axis)
            assert abs(abs(sign) - 1.0) < 1e-9, (name, skeleton.dof_names[i])
    return q


@pytest.fixture(scope="module")
def walk_files(tmp_path_factory):
    sk, ms = human()
    rng = np.random.default_rng(7)
    q = gait_q(sk, 300, RATE, rng=rng)
    tr = capture(ms, q, RATE, noise=0.002, gaps=0.05, rng=rng)
    d = tmp_path_factory.mktemp("fit")
    io.save(tr, d / "walk.c3d")
    io.save(tr, d / "walk.trc")
    return d, q, tr


@pytest.mark.parametrize("ext", ["c3d", "trc"])
def test_fit_writes_bvh_mot_report_and_plots(walk_files, ext, tmp_path):
    d, q_true, tr = walk_files
    sk, ms = human()
    out = tmp_path / "walk.bvh"
    rc = main(["fit", str(d / f"walk.{ext}"), "--rig", "human", "-o", str(out), "--mot", str(tmp_path / "walk.mot"),
               "--report", str(tmp_path / "r.json"), "--plots", str(tmp_path / "plots"), "--quiet"])
    assert rc == 0
    rep = json.loads((tmp_path / "r.json").read_text())
    for key in ("frames", "rate", "marker_rms_mm", "marker_max_mm", "per_marker_rms_mm", "limit_violations",
                "seconds", "frames_per_second", "solver", "thresholds", "failing_frames"):
        assert key in rep, key
    assert rep["frames"] == 300 and rep["rate"] == RATE and len(rep["marker_max_mm"]) == 300
    assert rep["limit_violations"] == 0 and rep["failing_frames"] == []
    assert sorted(p.name for p in (tmp_path / "plots").iterdir()) == sorted(rep["plots"])
    assert all((tmp_path / "plots" / p).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in rep["plots"])
    # the written file: joint names are the skeleton's, and it stays inside the limits
    motion = io.load(out)
    assert set(sk.joint_names) <= set(motion.skeleton.joint_names)
    q_file = q_from_written_bvh(motion, sk)
    assert metrics.limit_violations(q_file, sk.lower, sk.upper, tol=1e-6) == 0
    assert np.degrees(metrics.joint_angle_error(q_file, q_true, sk.dof_is_rotation)).mean() < 1.0
    # the residuals in the report are those of the written motion
    x_file = ms.positions(q_file)
    rms_file = metrics.marker_rms(metrics.marker_errors(x_file, tr.positions)) * 1e3
    np.testing.assert_allclose(rep["marker_rms_mm"], rms_file, atol=0.01)
    # the .mot has every DOF, angles back in radians
    table = io.load(tmp_path / "walk.mot")
    assert table.names == sk.dof_names
    np.testing.assert_allclose(table.values, q_file, atol=1e-5)
    assert not list(tmp_path.glob(".tmp-*"))  # nothing half-written left behind


def test_fit_with_mismatched_names_exits_2_and_says_why(walk_files, tmp_path, capsys):
    _, _, tr = walk_files
    wrong = Trajectories(tuple(f"M{i:02d}" for i in range(tr.n_markers)), tr.positions, RATE)
    io.save(wrong, tmp_path / "wrong.trc")
    rc = main(["fit", str(tmp_path / "wrong.trc"), "-o", str(tmp_path / "x.bvh"), "--report", str(tmp_path / "r.json")])
    assert rc == 2
    err = capsys.readouterr().err
    assert "wrong.trc" in err and "share only 0 marker name(s)" in err and "missing from the capture" in err
    assert not (tmp_path / "x.bvh").exists() and not (tmp_path / "r.json").exists()


def test_fit_strict_exits_1_when_frames_fail(walk_files, tmp_path):
    d, _, _ = walk_files
    rc = main(["fit", str(d / "walk.c3d"), "-o", str(tmp_path / "w.bvh"), "--report", str(tmp_path / "r.json"),
               "--max-threshold-mm", "1", "--strict", "--quiet"])
    assert rc == 1
    rep = json.loads((tmp_path / "r.json").read_text())
    assert rep["thresholds"]["max_mm"] == 1.0 and len(rep["failing_frames"]) == rep["frames"]


def test_fit_help_has_examples(capsys):
    with pytest.raises(SystemExit):
        main(["fit", "--help"])
    assert "examples:" in capsys.readouterr().out


def test_fit_with_a_subject_file_and_a_markerset(walk_files, tmp_path):
    """--subject takes a rig JSON; --markerset re-weights (here: drops the head markers)."""
    from mocap.rigs import load_rig, rig_to_dict

    d = walk_files[0]
    rig = load_rig("human")
    subject = tmp_path / "subject.json"
    subject.write_text(json.dumps(rig_to_dict(rig.skeleton, rig.markers, rig.sites)))
    lines = ['units = "m"', "[markers]"]
    for m in rig.markers.markers:
        w = 0.0 if m.joint == "head" else 1.0
        lines.append(f'{m.name} = {{ segment = "{m.joint}", weight = {w} }}')
    (tmp_path / "ms.toml").write_text("\n".join(lines) + "\n")
    rc = main(["fit", str(d / "walk.c3d"), "--subject", str(subject), "--markerset", str(tmp_path / "ms.toml"),
               "-o", str(tmp_path / "w.bvh"), "--report", str(tmp_path / "r.json"), "--quiet"])
    assert rc == 0
    rep = json.loads((tmp_path / "r.json").read_text())
    assert rep["limit_violations"] == 0 and rep["failing_frames"] == []


# --- marker-set files ---------------------------------------------------------------------------------

def test_markerset_toml_and_json_load_the_same(tmp_path):
    sk, ms = human()
    toml = tmp_path / "m.toml"
    toml.write_text('units = "mm"\n[markers.LASI]\nsegment = "pelvis"\noffset = [70, 120, 80]\nweight = 2\n'
                    '[markers.LHJC]\njoint = "hip_l"\n[markers.RASI]\nweight = 0.5\n')
    js = tmp_path / "m.json"
    js.write_text(json.dumps({"units": "mm", "markers": {
        "LASI": {"segment": "pelvis", "offset": [70, 120, 80], "weight": 2},
        "LHJC": {"joint": "hip_l"}, "RASI": {"weight": 0.5}}}))
    a = read_marker_set_file(toml, sk, base=ms)
    b = read_marker_set_file(js, sk, base=ms)
    for m in (a, b):
        assert m.names == ("LASI", "LHJC", "RASI")
        np.testing.assert_allclose(m.offsets[0], [0.07, 0.12, 0.08])
        np.testing.assert_allclose(m.offsets[1], 0.0)  # a joint-centre marker
        np.testing.assert_allclose(m.offsets[2], ms.offsets[ms.names.index("RASI")])  # kept from the base
        np.testing.assert_allclose(m.weights, [2.0, 1.0, 0.5])


def test_markerset_top_level_tables_without_a_markers_key(tmp_path):
    sk, _ = human()
    p = tmp_path / "m.toml"
    p.write_text('[C7]\nsegment = "spine_upper"\noffset = [-0.08, 0, 0.16]\n')
    m = read_marker_set_file(p, sk)
    assert m.names == ("C7",) and m.joints[0] == sk.joint_index("spine_upper")


@pytest.mark.parametrize("text, match", [
    ('[markers.X]\nsegment = "nose"\n', "unknown segment 'nose'"),
    ('[markers.X]\nsegment = "head"\nwieght = 1\n', "unknown key"),
    ('[markers.X]\nsegment = "head"\noffset = [1, 2]\n', "offset must be 3"),
    ('[markers.X]\nsegment = "head"\nweight = -1\n', "weight must be a number >= 0"),
    ('[markers.X]\noffset = [0, 0, 0]\n', "needs a 'segment'"),
    ('units = "furlong"\n[markers.X]\nsegment = "head"\n', "unknown length unit"),
    ("[markers\n", "invalid TOML"),
])
def test_markerset_errors_name_the_file_and_the_marker(tmp_path, text, match):
    sk, _ = human()
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(FormatError, match=match) as err:
        read_marker_set_file(p, sk)
    assert "bad.toml" in str(err.value)


def test_markerset_unknown_extension(tmp_path):
    sk, _ = human()
    (tmp_path / "m.yaml").write_text("x: 1\n")
    with pytest.raises(FormatError, match="use .toml or .json"):
        read_marker_set_file(tmp_path / "m.yaml", sk)
