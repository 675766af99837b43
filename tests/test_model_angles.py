"""The fit's leg angles in Plug-in Gait's conventions (retarget.ik.model_angles), compared with the
angles a Vicon C3D stores: signs from the skeleton's geometry, checked on gait (whose ranges are known)
and against the file's own PiG angles."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from mocap.model_outputs import ModelOutputs, compare_angles
from mocap.rigs import load_rig
from mocap.synth import MotionSpec, make_motion
from retarget.ik.model_angles import model_angle_comparison, pig_leg_angles

VICON = Path(__file__).parent / "data/real/c3d/c3dorg_sample23_Vicon_analysis.c3d"


def test_a_synthetic_walk_has_the_ranges_of_gait_in_pig_conventions():
    """Walking: the knee flexes ~60° in swing and is nearly straight at heel strike, the hip flexes
    ~30° forward and extends behind, the ankle dorsiflexes in stance — with PiG's signs (flexion and
    dorsiflexion positive), whatever the rig's own DOF axes."""
    rig = load_rig("human")
    m = make_motion(MotionSpec("walk", seconds=3.0, rate=60.0), rng=0, subject=rig)
    a = pig_leg_angles(m.skeleton, m.q)
    assert set(a) == {f"{s}{j}Angles" for s in "LR" for j in ("Hip", "Knee", "Ankle")}
    for side in "LR":
        knee, hip, ankle = (a[f"{side}{j}Angles"] for j in ("Knee", "Hip", "Ankle"))
        assert 40 < knee[:, 0].max() < 80 and knee[:, 0].min() > -10
        assert hip[:, 0].max() > 15 and hip[:, 0].min() < 0
        assert ankle[:, 0].max() > 0
        assert np.isnan(knee[:, 1:]).all() and np.isfinite(hip).all()  # the knee's other axes: not compared


def test_a_rig_without_the_leg_dofs_gives_nothing():
    arm = load_rig("robot_arm").skeleton
    assert pig_leg_angles(arm, np.zeros((2, arm.n_dofs))) == {}
    assert model_angle_comparison(ModelOutputs(("RKneeAngles",), ("angle",), np.ones((2, 1, 3))), arm,
                                  np.zeros((2, arm.n_dofs))) is None


def test_components_not_given_are_not_compared_and_keep_the_frames():
    stored = ModelOutputs(("RKneeAngles",), ("angle",), np.stack([np.linspace(0, 60, 10)] * 3, axis=-1)[:, None])
    ours = np.full((10, 3), np.nan)
    ours[:, 0] = stored.values[:, 0, 0] + 5.0
    (r,) = compare_angles(stored, {"RKneeAngles": ours})
    assert r.frames == 10 and r.mean_diff_deg[0] == pytest.approx(5.0) and np.isnan(r.rms_deg[1:]).all()


@pytest.mark.slow
def test_fit_compares_with_the_files_plug_in_gait_angles(tmp_path, capsys):
    """Vicon's own sample with PiG angles (its gaps written as zeros, in markers and angles alike):
    calibrated on the trial itself, the fit's hip and knee flexion move with Vicon's (r ≥ 0.99) at a
    constant offset (the models' joint definitions differ; ~+16° at the knee), and the report says so."""
    from retarget.cli import main

    subject, report = tmp_path / "s.json", tmp_path / "fit.json"
    assert main(["calibrate", str(VICON), "--posture", "none", "--frames", "60", "-o", str(subject), "--quiet"]) == 0
    assert main(["fit", str(VICON), "--subject", str(subject), "-o", str(tmp_path / "fit.bvh"),
                 "--report", str(report)]) == 0
    assert "the file's Plug-in Gait angles vs ours" in capsys.readouterr().out
    rows = {(r["output"], r["component"]): r for r in json.loads(report.read_text())["model_output_angles"]["compared"]}
    for side in "LR":
        assert rows[(f"{side}KneeAngles", "flexion")]["correlation"] >= 0.99
        assert rows[(f"{side}HipAngles", "flexion")]["correlation"] >= 0.99
        assert rows[(f"{side}HipAngles", "adduction")]["correlation"] >= 0.95
        assert 5 < rows[(f"{side}KneeAngles", "flexion")]["mean_diff_deg"] < 25
        assert rows[(f"{side}KneeAngles", "flexion")]["frames"] > 300  # of 694: the gaps and failed frames left out
