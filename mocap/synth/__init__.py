"""Synthetic motion capture with ground truth.

``synthesize(CaptureSpec(...), rng=seed) -> (Trajectories, Truth)`` makes a capture that looks like
an optical one — a subject drawn from the ``human`` rig (scaled segments, misplaced markers), one of
the procedural motions (:data:`MOTION_NAMES`), soft tissue, noise, gaps, label swaps, spikes, or a
full virtual studio with cameras, occlusion and triangulation — and tells exactly what it did
(:class:`Truth`, saved as ``.npz``). See ``docs/synth.md``.
"""

from mocap.lazy_exports import lazy_getattr

#: public name -> module that defines it (imported on first use: the generators need SciPy, and the
#: CLI help only the motion names)
_EXPORTS = {
    "draw_subject_rig": "mocap.synth.capture",
    "make_motion": "mocap.synth.capture",
    "make_subject": "mocap.synth.capture",
    "synthesize": "mocap.synth.capture",
    "default_seconds": "mocap.synth.motions",
    "generate_motion": "mocap.synth.motions",
    "CONTACT_SITES": "mocap.synth.plan",
    "GeneratedMotion": "mocap.synth.plan",
    "DEFAULT_SECONDS": "mocap.synth.motion_names",
    "MOTION_HELP": "mocap.synth.motion_names",
    "MOTION_NAMES": "mocap.synth.motion_names",
    "ArtifactSpec": "mocap.synth.spec",
    "CaptureSpec": "mocap.synth.spec",
    "MotionSpec": "mocap.synth.spec",
    "OpticalSpec": "mocap.synth.spec",
    "SubjectSpec": "mocap.synth.spec",
    "Subject": "mocap.synth.subject",
    "draw_subject": "mocap.synth.subject",
    "subject_from_rig": "mocap.synth.subject",
    "TRUTH_KEYS": "mocap.synth.truth",
    "TRUTH_VERSION": "mocap.synth.truth",
    "Truth": "mocap.synth.truth",
}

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

__getattr__ = lazy_getattr(__name__, _EXPORTS, globals())


def __dir__() -> list[str]:
    return sorted(__all__)
