"""``synthesize(spec, rng=…) -> (Trajectories, Truth)``: a synthetic optical capture with its ground truth.

The pipeline, each stage with its own random stream (so turning an artifact on or off does not
change the subject, the motion or the other artifacts for the same seed):

1. **subject** — drawn from the base rig (segment scales, marker misplacement), or given;
2. **motion** — a procedural motion of that subject (joint angles, contacts);
3. **markers_clean** — rigid forward kinematics with the true marker offsets;
4. **soft tissue** — markers wobble and slide on the flesh (``markers_true = clean + soft``);
5. **measurement** — either Gaussian 3-D noise, or the optical studio (projection into cameras,
   occlusion by the body, pixel noise, triangulation), plus Gaussian noise if asked for both;
6. **dropouts** — gaps of the requested total fraction;
7. **label swaps** — between markers that are near each other, on visible samples;
8. **spikes** — single-frame outliers on visible, unswapped samples.
"""

from __future__ import annotations

import json

import numpy as np

from mocap.errors import SpecificationError
from mocap.kinematics import attached_point_positions, forward_kinematics
from mocap.markers import Trajectories
from mocap.motion import Motion
from mocap.rigs import Rig
from mocap.synth.artifacts import (
    apply_swaps,
    draw_gaps,
    draw_spikes,
    draw_swaps,
    gaussian_noise,
    occlusion_weights,
)
from mocap.synth.cameras import ring_of_cameras
from mocap.synth.motions import default_seconds, generate_motion
from mocap.synth.occlusion import body_capsules, effective_radii
from mocap.synth.optical import optical_capture
from mocap.synth.plan import CONTACT_SITES
from mocap.synth.soft_tissue import soft_tissue
from mocap.synth.spec import CaptureSpec, MotionSpec, SubjectSpec
from mocap.synth.subject import Subject, draw_subject, subject_from_rig
from mocap.synth.truth import TRUTH_VERSION, Truth

__all__ = ["draw_subject_rig", "make_motion", "make_subject", "synthesize"]

_STREAMS = ("subject", "motion", "soft_tissue", "noise", "cameras", "optical", "gaps", "swaps", "spikes")


def make_subject(subject: SubjectSpec | Rig, *, rng: np.random.Generator) -> Subject:
    """The subject of a capture: drawn from a :class:`SubjectSpec`, or a given :class:`~mocap.rigs.Rig` as is."""
    if isinstance(subject, Rig):
        return subject_from_rig(subject)
    return draw_subject(subject, rng=rng)


def draw_subject_rig(spec: SubjectSpec | None = None, *, rng: np.random.Generator) -> Rig:
    """A drawn subject as a :class:`~mocap.rigs.Rig` (pass it as ``CaptureSpec.subject`` to capture it again)."""
    return draw_subject(spec, rng=rng).rig


def make_motion(spec: MotionSpec | str, *, rng: np.random.Generator | int,
                subject: SubjectSpec | Rig | Subject | None = None) -> Motion:
    """A procedural motion as a :class:`~mocap.motion.Motion` of the subject (default: the standard ``human``).

    ``meta`` holds ``contacts (F, 2)``, ``site_contacts (F, 6)`` and ``contact_sites``, as in the truth.
    """
    rng = np.random.default_rng(int(rng)) if isinstance(rng, (int, np.integer)) else rng
    ms = MotionSpec(spec) if isinstance(spec, str) else spec
    if isinstance(subject, Subject):
        sub = subject
    else:
        sub = make_subject(SubjectSpec() if subject is None else subject, rng=rng)
    g = generate_motion(sub, ms.name, seconds=ms.seconds, rate=ms.rate, speed=ms.speed, rng=rng)
    return Motion(sub.skeleton, g.q, ms.rate, {"synthetic": True, "motion": ms.name, "contacts": g.contacts,
                                                "site_contacts": g.site_contacts, "contact_sites": CONTACT_SITES})


def synthesize(spec: CaptureSpec, *, rng: np.random.Generator | int) -> tuple[Trajectories, Truth]:
    """A synthetic capture and its ground truth.

    Parameters
    ----------
    spec : what to capture (:class:`CaptureSpec`)
    rng : a generator, or an int seed (recorded in the truth)

    Returns
    -------
    trajectories : the capture as a studio would deliver it (metres, Z up, NaN gaps)
    truth : everything that went into it (:class:`~mocap.synth.truth.Truth`)
    """
    if not isinstance(spec, CaptureSpec):
        raise SpecificationError(f"synthesize needs a CaptureSpec, got {type(spec).__name__}")
    seed = -1
    if isinstance(rng, (int, np.integer)):
        seed = int(rng)
        rng = np.random.default_rng(seed)
    elif not isinstance(rng, np.random.Generator):
        raise SpecificationError(f"rng must be a numpy Generator or an int seed, got {type(rng).__name__}")
    streams = dict(zip(_STREAMS, rng.spawn(len(_STREAMS))))
    ms, art, opt = spec.motion, spec.artifacts, spec.optical

    # 1–3: subject, motion, rigid markers
    subject = make_subject(spec.subject, rng=streams["subject"])
    sk, mk = subject.skeleton, subject.markers
    seconds = default_seconds(ms.name, ms.speed) if ms.seconds is None else ms.seconds
    gen = generate_motion(subject, ms.name, seconds=seconds, rate=ms.rate, speed=ms.speed, rng=streams["motion"])
    T = forward_kinematics(sk, gen.q)
    clean = attached_point_positions(T, mk.joints, mk.offsets)
    site_joints, site_offsets = subject.rig.site_arrays()
    sites = attached_point_positions(T, site_joints, site_offsets)
    F, M = clean.shape[:2]

    # 4: soft tissue
    soft = soft_tissue(sk, mk, gen.q, T, clean, ms.rate, amplitude_m=art.soft_tissue_mm / 1000.0,
                       rng=streams["soft_tissue"])
    true_pos = clean + soft

    # 5: measurement
    cams: tuple = ()
    views = np.zeros((F, M), dtype=np.int64)
    if opt.enabled:
        xy = true_pos[..., :2].reshape(-1, 2)
        lo, hi = xy.min(axis=0), xy.max(axis=0)
        cams = ring_of_cameras(opt, streams["cameras"], centre=(lo + hi) / 2.0,
                               half_extent=np.maximum((hi - lo) / 2.0, 1.5))
        caps = body_capsules(subject)
        radii = effective_radii(subject, caps) if opt.occlusion else None
        result = optical_capture(cams, true_pos, caps.ends(T) if opt.occlusion else None, radii,
                                 pixel_noise=opt.pixel_noise_px, rng=streams["optical"], min_cameras=opt.min_cameras)
        measured = result.positions
        views = result.views
        occluded = ~np.isfinite(measured[..., 0])
    else:
        measured = true_pos.copy()
        occluded = np.zeros((F, M), dtype=bool)
    measured = measured + gaussian_noise((F, M, 3), art.noise_mm / 1000.0, streams["noise"])

    # 6: dropouts
    dropout = draw_gaps(F, M, art.gap_fraction, streams["gaps"], median_frames=art.gap_frames_median,
                        long_share=art.long_gap_share,
                        long_frames=(int(round(art.long_gap_seconds[0] * ms.rate)),
                                     int(round(art.long_gap_seconds[1] * ms.rate))),
                        weights=occlusion_weights(mk.names), available=~occluded)
    measured[dropout] = np.nan
    noise = measured - true_pos  # NaN where missing

    # 7: label swaps, 8: spikes
    events = draw_swaps(measured, art.swaps, streams["swaps"], span_frames=art.swap_frames,
                        max_distance=art.swap_distance_m)
    observed, swap_mask = apply_swaps(measured, events)
    spike_events, spike_offsets = draw_spikes(art.spikes, streams["spikes"],
                                              available=np.isfinite(observed[..., 0]) & ~swap_mask,
                                              size_cm=art.spike_cm)
    spike_mask = np.zeros((F, M), dtype=bool)
    if len(spike_events):
        observed[spike_events[:, 0], spike_events[:, 1]] += spike_offsets
        spike_mask[spike_events[:, 0], spike_events[:, 1]] = True

    meta = {"synthetic": True, "generator": "mocap.synth", "motion": ms.name, "seed": seed,
            "description": f"synthetic {ms.name} of subject {sk.name!r}"}
    traj = Trajectories(mk.names, observed, ms.rate, "m", "Z", (), 1, meta)
    spec_dict = spec.to_dict()
    spec_dict["motion"]["seconds"] = seconds
    truth = Truth(
        version=TRUTH_VERSION, rate=ms.rate, motion=ms.name, seed=seed, spec_json=json.dumps(spec_dict),
        subject_json=json.dumps(subject.to_dict(meta={"motion": ms.name, "seed": seed})),
        marker_names=np.array(mk.names), marker_joints=np.array([m.joint for m in mk.markers]),
        marker_offsets=mk.offsets, nominal_marker_offsets=subject.nominal_offsets,
        segment_scales=subject.segment_scales, markers_clean=clean, soft_tissue=soft, noise=noise,
        gap_mask=~np.isfinite(observed[..., 0]), occlusion_mask=occluded, dropout_mask=dropout,
        swap_mask=swap_mask, swap_events=events, spike_mask=spike_mask, spike_events=spike_events,
        spike_offsets=spike_offsets, joint_names=np.array(sk.joint_names), joint_positions=T[..., :3, 3],
        world_T_joint=T, dof_names=np.array(sk.dof_names), q=gen.q, contacts=gen.contacts,
        contact_sites=np.array(CONTACT_SITES), site_contacts=gen.site_contacts,
        site_names=np.array([s.name for s in subject.sites]), site_positions=sites,
        camera_names=np.array([c.name for c in cams], dtype=str),
        camera_matrices=np.array([c.K for c in cams]).reshape(-1, 3, 3),
        camera_distortion=np.array([c.distortion for c in cams]).reshape(-1, 5),
        camera_rvecs=np.array([c.rvec for c in cams]).reshape(-1, 3),
        camera_tvecs=np.array([c.tvec for c in cams]).reshape(-1, 3),
        camera_image_size=np.array([[c.width, c.height] for c in cams], dtype=np.int64).reshape(-1, 2),
        camera_views=views,
    )
    return traj, truth
