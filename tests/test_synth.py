"""Synthetic capture with ground truth: the truth is exact, the motions are sound, the artifacts are as asked."""

import json
import time

import numpy as np
import pytest

import mocap.io as io
from mocap import synth
from mocap.errors import FormatError, SpecificationError
from mocap.kinematics import attached_point_positions, forward_kinematics
from mocap.rigs import load_rig, rig_from_dict
from mocap.synth import (
    MOTION_NAMES,
    TRUTH_KEYS,
    ArtifactSpec,
    CaptureSpec,
    MotionSpec,
    SubjectSpec,
    Truth,
    draw_subject,
    generate_motion,
    synthesize,
)

FOOT_SITES = ("heel_sole_l", "ball_sole_l", "toe_tip_l", "heel_sole_r", "ball_sole_r", "toe_tip_r")
FOOT_JOINTS = ("ankle_l", "toe_l", "ankle_r", "toe_r")
#: short but complete versions of each motion (seconds), to keep the suite fast
SHORT = {"walk": 3.0, "run": 2.5, "jump": 3.0, "squat": 4.0, "reach": 6.0, "tpose": 1.0, "apose": 1.0, "rom": 33.0}


def capture(motion="walk", seconds=2.0, rate=60.0, seed=0, subject=None, **artifacts):
    spec = CaptureSpec(MotionSpec(motion, seconds, rate), subject or SubjectSpec(), ArtifactSpec(**artifacts))
    return synthesize(spec, rng=seed)


def test_every_exported_name_exists():
    for name in synth.__all__:
        assert hasattr(synth, name), name


def test_truth_keys_document_every_field():
    from dataclasses import fields

    assert {f.name for f in fields(Truth)} == set(TRUTH_KEYS)


def test_readme_section_documents_every_truth_key():
    from pathlib import Path

    text = (Path(synth.__file__).parents[2] / "docs" / "synth.md").read_text()
    missing = [k for k in TRUTH_KEYS if f"`{k}`" not in text]
    assert not missing, missing


# --- the truth is exact -------------------------------------------------------------------------------
def test_clean_capture_is_forward_kinematics_of_the_truth():
    traj, truth = capture("walk", 2.0, subject=SubjectSpec(segment_scale=0.12, misplace_m=0.03), seed=5)
    assert not np.isnan(traj.positions).any()
    # through the subject as written into the truth (JSON), not the in-memory one
    rig = truth.subject()
    T = forward_kinematics(rig.skeleton, truth.q)
    fk = attached_point_positions(T, rig.markers.joints, rig.markers.offsets)
    np.testing.assert_allclose(traj.positions, fk, atol=1e-6, rtol=0)
    np.testing.assert_allclose(truth.markers_clean, fk, atol=1e-9, rtol=0)
    np.testing.assert_allclose(rig.markers.offsets, truth.marker_offsets, atol=0)
    np.testing.assert_allclose(truth.joint_positions, T[..., :3, 3], atol=1e-9)
    assert tuple(truth.marker_names) == traj.names and tuple(truth.dof_names) == rig.skeleton.dof_names
    assert not truth.gap_mask.any() and not truth.swap_mask.any() and not truth.spike_mask.any()
    assert np.all(truth.soft_tissue == 0) and np.all(truth.noise == 0)
    assert traj.source_units == "m" and traj.source_up == "Z"


def test_clean_capture_round_trips_through_c3d_and_trc(tmp_path):
    traj, truth = capture("squat", 1.5)
    for ext, atol in ((".c3d", 2e-6), (".trc", 2e-6)):  # C3D stores float32 millimetres
        path = tmp_path / f"capture{ext}"
        io.save(traj, path)
        back = io.load(path)
        assert back.names == traj.names
        np.testing.assert_allclose(back.positions, truth.markers_clean, atol=atol, rtol=0)


def test_truth_file_round_trip(tmp_path):
    _, truth = capture("jump", 1.5, noise_mm=1.0, gap_fraction=0.03, swaps=1, spikes=2, soft_tissue_mm=2.0)
    path = truth.save(tmp_path / "truth.npz")
    back = Truth.load(path)
    for key in TRUTH_KEYS:
        a, b = getattr(truth, key), getattr(back, key)
        if isinstance(a, np.ndarray):
            np.testing.assert_array_equal(a, b, err_msg=key)
            assert not b.flags.writeable, key
        else:
            assert a == b, key
    assert back.subject().markers.n_markers == 41
    assert back.spec()["artifacts"]["swaps"] == 1
    with pytest.raises(FormatError):
        truth.save(tmp_path / "truth.json")
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(FormatError):
        Truth.load(tmp_path / "bad.npz")


def test_truth_arrays_are_read_only():
    _, truth = capture("tpose", 0.5)
    with pytest.raises(ValueError):
        truth.q[0, 0] = 1.0


# --- motions -----------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def scaled_subject():
    return draw_subject(SubjectSpec(height_scale=1.06, segment_scale=0.15, misplace_m=0.03),
                        rng=np.random.default_rng(11))


def _sites(subject, q):
    T = forward_kinematics(subject.skeleton, q)
    S = attached_point_positions(T, *subject.rig.site_arrays(list(FOOT_SITES)))
    foot = np.isin(subject.markers.joints, [subject.skeleton.joint_index(j) for j in FOOT_JOINTS])
    M = attached_point_positions(T, subject.markers.joints[foot], subject.markers.offsets[foot])
    return S, M


def foot_skating(site_positions, site_contacts):
    """Largest displacement (m) of a sole site from where it touched down, over its contact runs."""
    worst = 0.0
    for k in range(site_positions.shape[1]):
        c = site_contacts[:, k].astype(np.int8)
        edges = np.flatnonzero(np.diff(np.r_[0, c, 0]))
        for a, b in zip(edges[::2], edges[1::2]):
            worst = max(worst, float(np.linalg.norm(site_positions[a:b, k] - site_positions[a, k], axis=1).max()))
    return worst


@pytest.mark.parametrize("name", MOTION_NAMES)
def test_motion_is_within_limits_on_the_floor_and_does_not_skate(name, scaled_subject):
    rate = 60.0 if name == "rom" else 120.0
    g = generate_motion(scaled_subject, name, seconds=SHORT[name], rate=rate, rng=np.random.default_rng(3))
    sk = scaled_subject.skeleton
    assert g.q.shape == (int(round(SHORT[name] * rate)) + 1, sk.n_dofs)
    assert sk.limit_violations(g.q) == 0
    S, M = _sites(scaled_subject, g.q)
    assert S[..., 2].min() >= -0.005 and M[..., 2].min() >= -0.005
    assert S[..., 2].min() >= -1e-6, "the generator keeps the feet out of the floor, not just within 5 mm"
    assert foot_skating(S, g.site_contacts) < 1e-6
    # in a flat-foot contact, both sole sites of that foot are on the floor
    for i in range(2):
        c = g.contacts[:, i]
        if c.any():
            assert np.abs(S[c][:, 3 * i:3 * i + 2, 2]).max() < 1e-6
    assert np.nanmax(g.foot_residual, initial=0.0) < 1e-6


@pytest.mark.parametrize("name, flight", [("walk", False), ("run", True)])
def test_gaits_have_alternating_flat_foot_contacts(name, flight):
    _, truth = capture(name, 4.0, rate=120.0, seed=2)
    c = truth.contacts
    for i in range(2):
        runs = np.flatnonzero(np.diff(np.r_[0, c[:, i].astype(np.int8), 0]) == 1)
        assert len(runs) >= 2, "a flat-foot contact every stride"
    assert 0.05 < c.mean() < 0.4
    no_site = ~truth.site_contacts.any(axis=1)
    assert no_site.any() == flight, "running has a flight phase, walking never leaves the floor"
    S = truth.site_positions[:, [list(truth.site_names).index(s) for s in FOOT_SITES]]
    skate = foot_skating(S, truth.site_contacts)
    print(f"{name}: foot skating during contacts {skate * 1e3:.2e} mm, lowest sole site "
          f"{S[..., 2].min() * 1e3:.2e} mm")
    assert skate < 1e-6
    # the walk goes along +X through the origin
    pelvis = truth.joint_positions[:, 0]
    assert pelvis[-1, 0] - pelvis[0, 0] > 3.0 and abs(pelvis[len(pelvis) // 2, 0]) < 0.3


def test_range_of_motion_moves_every_joint_through_most_of_its_range():
    sub = synth.subject_from_rig(load_rig("human"))
    g = generate_motion(sub, "rom", rate=30.0, rng=np.random.default_rng(0))
    sk = sub.skeleton
    root = sk.roots[0]
    for i, d in enumerate(sk.dofs):
        if sk.dof_joint[i] == root:
            continue
        frac = np.ptp(g.q[:, i]) / (d.upper - d.lower)
        assert frac > 0.6, f"{d.name} covers only {frac:.0%} of its range"


def test_speed_changes_the_pace_and_duration_the_length():
    sub = synth.subject_from_rig(load_rig("human"))
    slow = generate_motion(sub, "walk", seconds=3.0, rate=60.0, speed=0.8, rng=np.random.default_rng(1))
    fast = generate_motion(sub, "walk", seconds=3.0, rate=60.0, speed=1.3, rng=np.random.default_rng(1))
    tx = sub.skeleton.dof_index("pelvis_tx")
    assert np.ptp(fast.q[:, tx]) > 1.4 * np.ptp(slow.q[:, tx])
    assert slow.q.shape[0] == 181


def test_a_ten_second_walk_is_fast():
    sub = synth.subject_from_rig(load_rig("human"))
    t0 = time.process_time()
    generate_motion(sub, "walk", seconds=10.0, rate=120.0, rng=np.random.default_rng(0))
    assert time.process_time() - t0 < 3.0


# --- subject -------------------------------------------------------------------------------------------
def test_subject_scaling_and_misplacement():
    spec = SubjectSpec(height_scale=0.9, segment_scale=0.15, misplace_m=0.03)
    sub = draw_subject(spec, rng=np.random.default_rng(4))
    base = load_rig("human")
    sk = sub.skeleton
    assert np.all(sub.segment_scales >= 0.9 * 0.85 - 1e-12) and np.all(sub.segment_scales <= 0.9 * 1.15 + 1e-12)
    for j, name in enumerate(sk.joint_names):  # left and right alike
        if name.endswith("_l"):
            assert sub.segment_scales[j] == sub.segment_scales[sk.joint_index(name[:-2] + "_r")]
    # a marker moves by at most 3 cm from its scaled nominal place (plus the floor clearance lift)
    mis = np.linalg.norm(sub.misplacement, axis=1)
    assert mis.max() <= 0.03 + 1e-9 and mis.mean() > 0.005
    np.testing.assert_allclose(sub.nominal_offsets,
                               base.markers.offsets * sub.segment_scales[base.markers.joints][:, None], atol=1e-12)
    # sites scale with their segments and the soles stand on the floor in the rest pose
    for s, b in zip(sub.sites, base.sites):
        np.testing.assert_allclose(s.offset, np.asarray(b.offset) * sub.segment_scales[sk.joint_index(s.joint)])
    T = forward_kinematics(sk, sk.zero_pose(1))
    soles = attached_point_positions(T, *sub.rig.site_arrays(["heel_sole_l", "ball_sole_r"]))
    np.testing.assert_allclose(soles[0, :, 2], 0.0, atol=1e-12)
    # the subject JSON is the rig format and reads back the same
    back = rig_from_dict(json.loads(json.dumps(sub.to_dict())))
    np.testing.assert_allclose(back.skeleton.offsets, sk.offsets, atol=0)
    np.testing.assert_allclose(back.markers.offsets, sub.markers.offsets, atol=0)
    assert [s.name for s in back.sites] == [s.name for s in sub.sites]


def test_a_given_subject_is_captured_as_it_is():
    rig = draw_subject(SubjectSpec(segment_scale=0.1, misplace_m=0.02), rng=np.random.default_rng(8)).rig
    _, truth = capture("tpose", 0.5, subject=rig)
    np.testing.assert_allclose(truth.marker_offsets, rig.markers.offsets, atol=0)
    np.testing.assert_allclose(truth.subject().skeleton.offsets, rig.skeleton.offsets, atol=0)


# --- artifacts -----------------------------------------------------------------------------------------
def test_noise_has_the_requested_sigma():
    traj, truth = capture("walk", 3.0, noise_mm=2.0, seed=1)
    e = traj.positions - truth.markers_clean
    sigma = e.std() * 1000
    print(f"noise: asked 2.0 mm, measured {sigma:.3f} mm")
    assert abs(sigma - 2.0) < 0.2
    np.testing.assert_allclose(truth.noise, e, atol=1e-12)


def test_gaps_have_the_requested_fraction_and_long_stretches():
    traj, truth = capture("walk", 4.0, gap_fraction=0.05, seed=2)
    frac = np.isnan(traj.positions[..., 0]).mean()
    print(f"gaps: asked 5 %, measured {100 * frac:.3f} %")
    assert abs(frac - 0.05) < 0.2 * 0.05
    np.testing.assert_array_equal(truth.gap_mask, np.isnan(traj.positions[..., 0]))
    np.testing.assert_array_equal(truth.dropout_mask, truth.gap_mask)
    longest = max(np.diff(np.flatnonzero(np.diff(np.r_[0, truth.gap_mask[:, m].astype(np.int8), 0]))).max(initial=0)
                  for m in range(truth.gap_mask.shape[1]))
    assert longest >= 0.5 * truth.rate, "some markers vanish for long stretches"
    ok = ~truth.gap_mask
    np.testing.assert_allclose(traj.positions[ok], truth.markers_clean[ok], atol=1e-12)


def test_swaps_and_spikes_come_in_the_requested_numbers_and_are_marked():
    traj, truth = capture("walk", 4.0, swaps=3, spikes=5, seed=3)
    assert len(truth.swap_events) == 3 and truth.spike_mask.sum() == 5
    P, C = traj.positions, truth.markers_clean
    for start, stop, a, b in truth.swap_events:
        assert 6 <= stop - start <= 60
        np.testing.assert_allclose(P[start:stop, a], C[start:stop, b], atol=1e-12)
        np.testing.assert_allclose(P[start:stop, b], C[start:stop, a], atol=1e-12)
        assert truth.swap_mask[start:stop, [a, b]].all()
        assert np.linalg.norm(C[start, a] - C[start, b]) < 0.15, "swaps are between nearby markers"
    assert truth.swap_mask.sum() == sum(2 * (e[1] - e[0]) for e in truth.swap_events)
    for (f, m), off in zip(truth.spike_events, truth.spike_offsets):
        assert 0.03 <= np.linalg.norm(off) <= 0.10
        np.testing.assert_allclose(P[f, m], C[f, m] + off, atol=1e-12)
    assert not (truth.spike_mask & truth.swap_mask).any()
    clean = ~truth.swap_mask & ~truth.spike_mask
    np.testing.assert_allclose(P[clean], C[clean], atol=1e-12)


def test_soft_tissue_moves_markers_a_few_millimetres_with_the_motion():
    traj, truth = capture("run", 2.0, soft_tissue_mm=3.0, seed=4)
    st = np.linalg.norm(truth.soft_tissue, axis=-1)
    rms = np.sqrt((st ** 2).mean()) * 1000
    print(f"soft tissue 3 mm: rms {rms:.2f} mm, max {st.max() * 1000:.2f} mm")
    assert 0.3 < rms < 4.0 and st.max() <= 0.006 + 1e-9
    np.testing.assert_allclose(traj.positions, truth.markers_clean + truth.soft_tissue, atol=1e-12)
    # thigh markers move more than head markers
    names = list(truth.marker_names)
    assert st[:, names.index("LTHI")].mean() > st[:, names.index("LFHD")].mean()


def test_realistic_preset_and_overrides():
    a = ArtifactSpec.realistic()
    assert a.noise_mm > 0 and a.gap_fraction > 0 and a.swaps > 0 and a.spikes > 0 and a.soft_tissue_mm > 0
    assert ArtifactSpec.realistic(swaps=0).swaps == 0
    assert not ArtifactSpec().any


# --- randomness ----------------------------------------------------------------------------------------
def test_deterministic_for_a_seed_and_different_for_another():
    kw = {"noise_mm": 1.0, "gap_fraction": 0.02, "swaps": 1, "spikes": 1, "soft_tissue_mm": 2.0,
              "subject": SubjectSpec(segment_scale=0.1, misplace_m=0.02)}
    a, ta = capture("walk", 1.5, seed=7, **kw)
    b, tb = capture("walk", 1.5, seed=7, **kw)
    c, tc = capture("walk", 1.5, seed=8, **kw)
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(ta.q, tb.q)
    assert not np.allclose(ta.q, tc.q) and not np.allclose(ta.marker_offsets, tc.marker_offsets)
    assert not np.array_equal(a.positions, c.positions, equal_nan=True)


def test_artifacts_do_not_change_the_subject_or_the_motion():
    _, clean = capture("walk", 1.5, seed=9, subject=SubjectSpec(segment_scale=0.1))
    _, noisy = capture("walk", 1.5, seed=9, subject=SubjectSpec(segment_scale=0.1), noise_mm=2.0, swaps=2)
    np.testing.assert_array_equal(clean.q, noisy.q)
    np.testing.assert_array_equal(clean.markers_clean, noisy.markers_clean)


# --- validation ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("make, words", [
    (lambda: MotionSpec("walkk"), "available"),
    (lambda: MotionSpec("walk", rate=0), "rate"),
    (lambda: MotionSpec("walk", speed=3.0), "speed"),
    (lambda: SubjectSpec(segment_scale=0.5), "segment_scale"),
    (lambda: ArtifactSpec(noise_mm=-1), "noise_mm"),
    (lambda: ArtifactSpec(gap_fraction=0.9), "gap_fraction"),
    (lambda: ArtifactSpec(swaps=1.5), "swaps"),
    (lambda: synth.OpticalSpec(cameras=1), "cameras"),
    (lambda: CaptureSpec(motion="walk"), "MotionSpec"),
])
def test_specification_errors_name_the_problem(make, words):
    with pytest.raises(SpecificationError, match=words):
        make()


def test_synthesize_needs_a_generator_or_a_seed():
    with pytest.raises(SpecificationError, match="rng"):
        synthesize(CaptureSpec(), rng="zero")
