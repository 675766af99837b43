"""Up axis and units from what the data show (mocap.frame_guess), on real files and on rotated and
rescaled copies of them; a wrong up axis is caught before a fit or calibration reports garbage.

The truth of each real file is independent of the guesser: the C3D files are Z up in millimetres
(their POINT:UNITS, checked against the heights in EXPECTED.md; IST_Gait is in metres), the OpenSim TRCs Y up in mm, except
the two copies of OpenSim's walking5 data, which are Z up although a TRC is read Y up by default
(their pelvis markers sit 0.9 m above the feet along the file's Z).
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from mocap.errors import FormatWarning, FrameWarning, SpecificationError
from mocap.frame_guess import CANDIDATE_UNITS, guess_capture_frame, guess_skeleton_frame, landmark_class
from mocap.io import load
from mocap.kinematics import rest_transforms
from mocap.units import UP_AXES, zup_from_up

DATA = Path(__file__).resolve().parent / "data"
#: file -> (up, units) of the file, as stated above
CAPTURES = {
    "real/c3d/c3dorg_sample00_Codamotion_gaitwands_19970212.c3d": ("Z", "mm"),
    "real/c3d/c3dorg_sample00_IST_Gait_with_EMG.c3d": ("Z", "m"),
    "real/c3d/c3dorg_sample00_MAC_Sample_Jump2.c3d": ("Z", "mm"),
    "real/c3d/c3dorg_sample01_Eb015pi.c3d": ("Z", "mm"),
    "real/c3d/c3dorg_sample23_Vicon_analysis.c3d": ("Z", "mm"),
    "real/c3d/opensim_walking5.c3d": ("Z", "mm"),
    "real/trc/opensim_subject01_walk1.trc": ("Y", "mm"),
    "real/trc/opensim_std_walking5_markers.trc": ("Z", "mm"),
    "real/trc/opensim_dataWithBlanksForMissingMarkers.trc": ("Z", "mm"),
    "opensim/subject01_static.trc": ("Y", "mm"),
}
BVH = sorted((DATA / "real" / "bvh").glob("*.bvh"))
UNITS = {"mm": 1e-3, "cm": 1e-2, "m": 1.0, "in": 0.0254}


def read_upright(rel: str):
    """The capture read with its true up axis (no frame warning expected)."""
    up, _ = CAPTURES[rel]
    with warnings.catch_warnings():
        warnings.simplefilter("error", FrameWarning)
        warnings.simplefilter("ignore", FormatWarning)  # header/data disagreements: tested elsewhere
        return load(DATA / rel, up=up)


def as_file(positions: np.ndarray, up: str, metres_per_unit: float) -> np.ndarray:
    """Internal (metres, Z up) positions written as a file with ``up`` and that unit would hold them."""
    return np.einsum("ij,...j->...i", zup_from_up(up).T, positions) / metres_per_unit


def test_landmark_names():
    assert landmark_class("A22:RHEE") == "foot" and landmark_class("LASI") == "pelvis"
    assert landmark_class("RFHD") == "head" and landmark_class("LeftToeBase") == "foot"
    assert landmark_class("RKNE") is None and landmark_class("Hips") == "pelvis"


@pytest.mark.parametrize("rel", ["real/c3d/opensim_walking5.c3d", "opensim/subject01_static.trc"])
def test_rotated_and_rescaled_copies_of_a_walk_and_a_static_trial(rel):
    t = read_upright(rel)
    for up in UP_AXES:
        for unit, s in UNITS.items():
            g = guess_capture_frame(as_file(t.positions, up, s), t.names)
            assert not g.low_confidence, (up, unit, g.describe())
            assert (g.up, g.units) == (up, unit), (up, unit, g.describe())


@pytest.mark.slow
def test_every_real_capture_and_its_rotated_rescaled_copies_are_guessed_or_flagged():
    """Slow: 10 real captures × 6 up axes × 4 units; none may be guessed wrong with confidence."""
    wrong, flagged, total = [], 0, 0
    for rel, (file_up, file_unit) in CAPTURES.items():
        t = read_upright(rel)
        raw = as_file(t.positions, file_up, UNITS[file_unit])  # the file as it is
        g = guess_capture_frame(raw, t.names)
        assert g.up == file_up, (rel, g.describe())
        for up in UP_AXES:
            for unit, s in UNITS.items():
                total += 1
                g = guess_capture_frame(as_file(t.positions, up, s), t.names)
                if g.low_confidence:
                    flagged += 1
                elif (g.up, g.units) != (up, unit):
                    wrong.append((rel, up, unit, g.describe()))
    assert not wrong, wrong
    assert flagged <= total // 10, f"{flagged} of {total} flagged low-confidence"


def test_the_z_up_trc_read_as_y_up_says_so_and_reads_upright_with_up_z():
    path = DATA / "real/trc/opensim_std_walking5_markers.trc"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FormatWarning)
        with pytest.warns(FrameWarning, match=r"look Z up.*--up Z"):
            load(path)
    read_upright("real/trc/opensim_std_walking5_markers.trc")  # no FrameWarning


@pytest.mark.parametrize("path", BVH, ids=lambda p: p.name)
def test_bvh_skeletons_rotated_and_rescaled(path):
    m = load(path)
    g0 = m.meta["frame_guess"]
    assert g0["up"] == "Y" and not g0["low_confidence"], g0
    if g0.get("pose") == "middle frame":  # the file's rest pose does not stand; the reader used a frame
        pose = m.frames(slice(m.n_frames // 2, m.n_frames // 2 + 1)).joint_positions()[0]
    else:
        pose = rest_transforms(m.skeleton)[:, :3, 3]  # metres, Z up
    units = dict(UNITS, cmu=CANDIDATE_UNITS["cmu"])
    for up in UP_AXES:
        for unit, s in units.items():
            g = guess_skeleton_frame(as_file(pose, up, s), m.skeleton.joint_names, m.skeleton.parents)
            assert not g.low_confidence and (g.up, g.units) == (up, unit), (up, unit, g.describe())


def test_the_cmu_unit_is_found_without_being_told():
    m = load(DATA / "real/bvh/cmu_12_01_walk_cgspeed.bvh")
    assert m.meta["frame_guess"]["units"] == "cmu"
    height = np.ptp(m.joint_positions()[0, :, 2])
    assert 1.4 < height < 2.0


def test_a_wrong_up_is_caught_before_a_calibration_or_a_fit():
    from mocap import load_rig
    from mocap.markersets import load_marker_set
    from retarget.calibration import calibrate
    from retarget.ik import MarkerIK

    with pytest.warns(FrameWarning, match="--up Y"):
        static = load(DATA / "opensim/subject01_static.trc", up="Z")  # it is Y up
    rig = load_rig("human")
    markers = load_marker_set("gait2354", rig.skeleton)
    with pytest.raises(SpecificationError, match=r"does not stand up.*--up Y"):
        calibrate(static, markers)
    with pytest.raises(SpecificationError, match=r"does not stand up.*--up Y"):
        MarkerIK(markers).solve(static.frames(slice(0, 5)))
