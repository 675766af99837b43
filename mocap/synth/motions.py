"""The procedural motions by name, with their natural durations.

``generate_motion(subject, "walk", seconds=10, rate=120, speed=1.0, rng=rng)`` returns a
:class:`~mocap.synth.plan.GeneratedMotion`: joint angles inside the limits, feet on the floor,
contacts per foot and per sole site. See the modules for each motion: :mod:`~mocap.synth.gait`
(walk, run), :mod:`~mocap.synth.standing` (tpose, apose, squat, reach), :mod:`~mocap.synth.jump`,
:mod:`~mocap.synth.rom`.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from mocap.errors import SpecificationError
from mocap.synth import gait, jump, rom, standing
from mocap.synth.foot import feet_of
from mocap.synth.motion_names import DEFAULT_SECONDS, MOTION_HELP, MOTION_NAMES
from mocap.synth.plan import GeneratedMotion
from mocap.synth.subject import Subject

__all__ = ["DEFAULT_SECONDS", "MOTION_HELP", "MOTION_NAMES", "default_seconds", "generate_motion"]

_GENERATORS: dict[str, Callable[..., GeneratedMotion]] = {
    "walk": lambda sub, feet, **kw: gait.gait(sub, feet, running=False, **kw),
    "run": lambda sub, feet, **kw: gait.gait(sub, feet, running=True, **kw),
    "jump": jump.jump,
    "squat": standing.squat,
    "reach": standing.reach,
    "tpose": standing.tpose,
    "apose": standing.apose,
    "rom": rom.rom,
}


def default_seconds(name: str, speed: float = 1.0) -> float:
    """The natural length of a motion (``rom`` and cyclic motions play faster at higher speed)."""
    if name not in DEFAULT_SECONDS:
        raise SpecificationError(f"unknown motion {name!r}; available: {', '.join(MOTION_NAMES)}")
    return DEFAULT_SECONDS[name] / speed if name == "rom" else DEFAULT_SECONDS[name]


def generate_motion(subject: Subject, name: str, *, seconds: float | None = None, rate: float = 120.0,
                    speed: float = 1.0, rng: np.random.Generator) -> GeneratedMotion:
    """A procedural motion of ``subject`` (a skeleton with the ``human`` rig's joints, DOFs and sites).

    Parameters
    ----------
    name : one of :data:`MOTION_NAMES`
    seconds : duration (default :func:`default_seconds`); the result has ``round(seconds × rate) + 1`` frames
    rate : frames per second
    speed : tempo factor, 1 = typical
    rng : draws the variations of the motion (stride, sway, amplitudes)
    """
    if name not in _GENERATORS:
        raise SpecificationError(f"unknown motion {name!r}; available: {', '.join(MOTION_NAMES)}")
    seconds = default_seconds(name, speed) if seconds is None else float(seconds)
    feet = feet_of(subject)
    g = _GENERATORS[name](subject, feet, seconds=seconds, rate=rate, speed=speed, rng=rng)
    sk = subject.skeleton
    q = sk.clip_to_limits(g.q)  # the plans stay inside; this only removes round-off
    return GeneratedMotion(q, g.contacts, g.site_contacts, g.foot_residual)
