"""Synthetic motion capture with ground truth.

``synthesize(CaptureSpec(...), rng=seed) -> (Trajectories, Truth)`` makes a capture that looks like
an optical one — a subject drawn from the ``human`` rig (scaled segments, misplaced markers), one of
the procedural motions (:data:`MOTION_NAMES`), soft tissue, noise, gaps, label swaps, spikes, or a
full virtual studio with cameras, occlusion and triangulation — and tells exactly what it did
(:class:`Truth`, saved as ``.npz``). See ``docs/synth.md``.
"""

from mocap.synth.capture import draw_subject_rig, make_motion, make_subject, synthesize
from mocap.synth.motions import (
    DEFAULT_SECONDS,
    MOTION_HELP,
    default_seconds,
    generate_motion,
)
from mocap.synth.plan import CONTACT_SITES, GeneratedMotion
from mocap.synth.spec import (
    MOTION_NAMES,
    ArtifactSpec,
    CaptureSpec,
    MotionSpec,
    OpticalSpec,
    SubjectSpec,
)
from mocap.synth.subject import Subject, draw_subject, subject_from_rig
from mocap.synth.truth import TRUTH_KEYS, TRUTH_VERSION, Truth

__all__ = [
    "CONTACT_SITES",
    "DEFAULT_SECONDS",
    "MOTION_HELP",
    "MOTION_NAMES",
    "TRUTH_KEYS",
    "TRUTH_VERSION",
    "ArtifactSpec",
    "CaptureSpec",
    "GeneratedMotion",
    "MotionSpec",
    "OpticalSpec",
    "Subject",
    "SubjectSpec",
    "Truth",
    "default_seconds",
    "draw_subject",
    "draw_subject_rig",
    "generate_motion",
    "make_motion",
    "make_subject",
    "subject_from_rig",
    "synthesize",
]
