"""Motions on the spot: T-pose and A-pose with sway, squats, reaches, and the plan they share.

:func:`standing_plan` builds a :data:`~mocap.synth.plan.Plan` from keyframed DOF curves
(:class:`~mocap.synth.keytrack.KeyTrack`), two footprints, and optionally a heel rise (the feet roll
about the toe joints, as before a jump) and free stretches of a leg (a foot lifted off the floor, a
flight). The pelvis is keyed as a world position: ``pelvis_x``/``pelvis_y`` in metres from the middle
of the feet and ``pelvis_height`` as a fraction of the subject's standing pelvis height.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from mocap.kinematics import rest_transforms
from mocap.synth.curves import wander
from mocap.synth.foot import Foot
from mocap.synth.keytrack import KeyTrack
from mocap.synth.leg_ik import FootTarget
from mocap.synth.plan import GeneratedMotion, PlanFrames, Poser, realize
from mocap.synth.subject import Subject

__all__ = ["ARMS_DOWN", "Footprint", "apose", "crouch", "footprints", "reach", "squat", "standing_plan", "tpose"]

_D = np.pi / 180.0

#: Relaxed arms hanging at the sides (radians), ``{}`` is the side.
ARMS_DOWN = {"shoulder_{}_abd": -84 * _D, "shoulder_{}_flex": 4 * _D, "shoulder_{}_rot": 8 * _D,
             "elbow_{}_flex": 12 * _D, "forearm_{}_pron": 20 * _D, "wrist_{}_flex": 5 * _D}

_PSEUDO = ("pelvis_x", "pelvis_y", "pelvis_height")


def sided(values: dict[str, float]) -> dict[str, float]:
    """Expand ``{}`` names to both sides."""
    out = {}
    for k, v in values.items():
        if "{}" in k:
            out[k.format("l")] = v
            out[k.format("r")] = v
        else:
            out[k] = v
    return out


class Footprint:
    """Where a planted foot stands: ankle ``xy`` (m, world) and ``yaw`` (rad, toes outward positive)."""

    def __init__(self, foot: Foot, xy: tuple[float, float], yaw: float):
        self.foot, self.xy, self.yaw = foot, np.asarray(xy, dtype=float), float(yaw)
        self.R_flat = foot.rotation(foot.sign * yaw, 0.0)
        self.ankle_flat = np.array([self.xy[0], self.xy[1], foot.flat_ankle_height()])

    def pose(self, pitch: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Ankle ``(F, 3)`` and rotation ``(F, 3, 3)`` with the heel raised by ``-pitch`` about the toe joint."""
        f = self.foot
        pitch = np.minimum(np.asarray(pitch, dtype=float), 0.0)
        R = f.rotation(np.full_like(pitch, f.sign * self.yaw), pitch)
        pivot = self.ankle_flat + self.R_flat @ f.toe_joint
        return f.ankle_from_pivot(pivot, f.toe_joint, R), R


def footprints(subject: Subject, feet: tuple[Foot, ...], *, extra_width: float = 0.0, toe_out: float = 5 * _D,
               x: float = 0.0) -> tuple[Footprint, ...]:
    """Feet under the hips (as in the rest pose) moved apart by ``extra_width``, turned out by ``toe_out``."""
    sk = subject.skeleton
    T = rest_transforms(sk)
    out = []
    for foot in feet:
        y = T[foot.ankle, 1, 3] + foot.sign * extra_width / 2.0
        out.append(Footprint(foot, (x, y), toe_out))
    return tuple(out)


def standing_plan(subject: Subject, feet: tuple[Foot, ...], prints: tuple[Footprint, ...], track: KeyTrack, *,
                  wanders: dict[str, Callable] | None = None,
                  pelvis_z: Callable[[np.ndarray], np.ndarray] | None = None,
                  heel_pitch: Callable[[np.ndarray], np.ndarray] | None = None,
                  free: Callable[[np.ndarray], np.ndarray] | None = None,
                  toe: Callable[[np.ndarray, int], np.ndarray] | None = None,
                  swing_keys=None, rest_at_keys: bool = False, land_at_rest: bool = False):
    """A plan for a motion on the spot.

    track : keyed DOFs (any DOF name) plus ``pelvis_x``, ``pelvis_y`` (m, world, from the feet's
        middle) and ``pelvis_height`` (fraction of the standing pelvis height)
    wanders : DOF name → ``f(t)`` added on top (small random sway), or None
    pelvis_z : world pelvis height ``f(t)`` replacing the keyed one (a ballistic flight)
    heel_pitch : ``f(t) -> (n,)`` ≤ 0, both heels raised about the toe joints
    free : ``f(t) -> (n, 2)`` bool, stretches where a leg is not planted (bridged by
        :func:`~mocap.synth.plan.realize` through ``swing_keys``)
    toe : ``f(t, side) -> (n,)`` toe angle where a leg is free (default: flat)
    swing_keys, rest_at_keys, land_at_rest : see :class:`~mocap.synth.plan.PlanFrames`
    """
    sk = subject.skeleton
    root = sk.roots[0]
    z_stand = float(sk.offsets[root, 2])
    centre = np.mean([p.xy for p in prints], axis=0)
    names = [n for n in track.names() if n not in _PSEUDO]
    wanders = wanders or {}

    def plan(t: np.ndarray) -> PlanFrames:
        n = t.size
        pose = Poser(sk, n)
        for name in names:
            pose.set(name, track.value(name, t))
        for name, f in wanders.items():
            if name not in _PSEUDO:
                pose.add(name, f(t))
        pose.set("pelvis_tx", centre[0] + track.value("pelvis_x", t) + wanders.get("pelvis_x", lambda t: 0.0)(t)
                 - sk.offsets[root, 0])
        pose.set("pelvis_ty", centre[1] + track.value("pelvis_y", t) + wanders.get("pelvis_y", lambda t: 0.0)(t)
                 - sk.offsets[root, 1])
        z = pelvis_z(t) if pelvis_z is not None else z_stand * track.value("pelvis_height", t)
        pitch = np.zeros(n) if heel_pitch is None else np.minimum(heel_pitch(t), 0.0)
        lifted = np.zeros((n, 2), dtype=bool) if free is None else free(t)
        targets = []
        contacts = np.zeros((n, 2), dtype=bool)
        site_contacts = np.zeros((n, 6), dtype=bool)
        for i, (foot, fp) in enumerate(zip(feet, prints)):
            ankle, R = fp.pose(pitch)
            on = ~lifted[:, i]
            targets.append(FootTarget(on, ankle, R, lifted[:, i]))
            flat = on & (pitch > -1e-12)
            toe_angle = foot.toe_flat - pitch
            if toe is not None:
                toe_angle = np.where(lifted[:, i], toe(t, i), toe_angle)
            pose.q[:, foot.toe_dof] = toe_angle
            contacts[:, i] = flat
            site_contacts[:, 3 * i:3 * i + 3] = np.stack([flat, flat, on], axis=1)
        pose.clip()
        return PlanFrames(pose.q, z, tuple(targets), contacts, site_contacts,
                          None if swing_keys is None else swing_keys, rest_at_keys, land_at_rest)

    if free is not None:
        plan.free_mask = free  # type: ignore[attr-defined]
    return plan


def crouch(subject: Subject, feet, prints, *, thigh: float, lean: float) -> tuple[float, float]:
    """Pelvis ``(height fraction, x shift from the footprints)`` of a crouch, from the leg geometry.

    The shank leans ``lean`` forward from vertical and the thigh is ``thigh`` above horizontal
    (radians; 0 is a parallel squat), in the sagittal plane of the left leg.
    """
    sk = subject.skeleton
    z_stand = float(sk.offsets[sk.roots[0], 2])
    foot = feet[0]
    l1, l2 = (float(np.linalg.norm(sk.offsets[j])) for j in (foot.knee, foot.ankle))
    knee = np.array([l2 * np.sin(lean), foot.flat_ankle_height() + l2 * np.cos(lean)])
    hip = knee + l1 * np.array([-np.cos(thigh), np.sin(thigh)])
    return float(hip[1] / z_stand), float(hip[0] - prints[0].xy[0])


def _sway(rng: np.random.Generator, amplitude: float = 1.0) -> dict[str, Callable]:
    """Small postural sway and fidgeting of a person standing still."""
    a = amplitude
    w = {
        "pelvis_x": wander(rng, amplitude=0.004 * a, period=6.0),
        "pelvis_y": wander(rng, amplitude=0.004 * a, period=7.0),
        "pelvis_yaw": wander(rng, amplitude=0.8 * a * _D, period=6.0),
        "pelvis_tilt": wander(rng, amplitude=0.5 * a * _D, period=5.0),
        "spine_lower_flex": wander(rng, amplitude=0.6 * a * _D, period=4.0),  # breathing-ish
        "spine_upper_flex": wander(rng, amplitude=0.6 * a * _D, period=4.0),
        "neck_flex": wander(rng, amplitude=1.5 * a * _D, period=4.0),
        "head_twist": wander(rng, amplitude=3.0 * a * _D, period=3.0),
        "head_bend": wander(rng, amplitude=1.0 * a * _D, period=4.0),
    }
    for side in ("l", "r"):
        w[f"shoulder_{side}_abd"] = wander(rng, amplitude=1.5 * a * _D, period=4.0)
        w[f"shoulder_{side}_flex"] = wander(rng, amplitude=1.5 * a * _D, period=4.0)
        w[f"elbow_{side}_flex"] = wander(rng, amplitude=1.0 * a * _D, period=3.0)
        w[f"wrist_{side}_flex"] = wander(rng, amplitude=2.0 * a * _D, period=3.0)
    return w


def _frames(seconds: float, rate: float) -> np.ndarray:
    return np.arange(int(round(seconds * rate)) + 1) / rate


def _static(subject: Subject, feet, arms: dict[str, float], *, seconds: float, rate: float,
            rng: np.random.Generator) -> GeneratedMotion:
    prints = footprints(subject, feet, toe_out=rng.uniform(2, 6) * _D)
    neutral = sided(arms) | {"pelvis_height": 0.992}
    track = KeyTrack(neutral)
    plan = standing_plan(subject, feet, prints, track, wanders=_sway(rng))
    return realize(subject, feet, plan, _frames(seconds, rate), rate=rate)


def tpose(subject: Subject, feet, *, seconds: float, rate: float, speed: float = 1.0,
          rng: np.random.Generator) -> GeneratedMotion:
    """Standing in the T-pose (arms out, palms down), swaying a little: a static calibration trial."""
    return _static(subject, feet, {"elbow_{}_flex": 3 * _D, "wrist_{}_flex": 0.0}, seconds=seconds, rate=rate, rng=rng)


def apose(subject: Subject, feet, *, seconds: float, rate: float, speed: float = 1.0,
          rng: np.random.Generator) -> GeneratedMotion:
    """Standing in the A-pose (arms 45° down), swaying a little."""
    return _static(subject, feet, {"shoulder_{}_abd": -45 * _D, "elbow_{}_flex": 10 * _D,
                                   "forearm_{}_pron": 10 * _D}, seconds=seconds, rate=rate, rng=rng)


def squat(subject: Subject, feet, *, seconds: float, rate: float, speed: float = 1.0,
          rng: np.random.Generator) -> GeneratedMotion:
    """Body-weight squats: hips back and down toward parallel, arms forward, feet planted flat.

    The bottom of each squat comes from the subject's own leg geometry (:func:`crouch`), and is made
    more upright if an ankle would reach its dorsiflexion limit.
    """
    prints = footprints(subject, feet, extra_width=0.12, toe_out=rng.uniform(10, 16) * _D)
    sk = subject.skeleton
    period = 3.2 / speed
    gap = 0.2 / speed
    starts = 0.8 + np.arange(max(1, int((seconds - 0.8) // (period + gap)))) * (period + gap)
    depths = rng.uniform(0.75, 0.95, starts.size)
    sway = _sway(rng, 0.5)
    dorsi = np.array([f.leg_dofs[4] for f in feet])
    lean = 16 * _D
    for _ in range(4):
        track = KeyTrack(sided(ARMS_DOWN) | {"pelvis_height": 0.99})
        rest = {"pelvis_height": 0.99, "pelvis_x": 0.0, "pelvis_tilt": 0.0, "spine_lower_flex": 0.0,
                    "spine_mid_flex": 0.0, "neck_flex": 0.0, "head_flex": 0.0}
        arms_rest = {"shoulder_{}_flex": 4 * _D, "elbow_{}_flex": 12 * _D}
        for t, depth in zip(starts, depths):
            height, shift = crouch(subject, feet, prints, thigh=(1.0 - depth) * 30 * _D, lean=lean)
            down, low, up = t + 0.45 * period, t + 0.55 * period, t + period
            low_pose = {"pelvis_height": height, "pelvis_x": shift, "pelvis_tilt": 24 * _D * depth,
                            "spine_lower_flex": 8 * _D * depth, "spine_mid_flex": 6 * _D * depth,
                            "neck_flex": -14 * _D * depth, "head_flex": -10 * _D * depth}
            arms_out = {"shoulder_{}_flex": 80 * _D * depth, "elbow_{}_flex": 8 * _D}
            track.key(t, **rest).both(t, **arms_rest)
            track.key(down, **low_pose).key(low, **low_pose).both(down, **arms_out).both(low, **arms_out)
            track.key(up, **rest).both(up, **arms_rest)
        plan = standing_plan(subject, feet, prints, track, wanders=sway)
        g = realize(subject, feet, plan, _frames(seconds, rate), rate=rate)
        if np.nanmax(g.foot_residual, initial=0.0) < 1e-6 and not (g.q[:, dorsi] > sk.upper[dorsi] - 1e-6).any():
            break
        lean -= 4 * _D
    return g


#: Reaches: (name, arm pose, trunk and pelvis pose) — the reaching arm's DOFs with ``{}`` for its side,
#: and the spine bending or twisting toward the target (mirrored for the right arm).
_REACHES = (
    ("forward", {"shoulder_{}_abd": -80 * _D, "shoulder_{}_flex": 88 * _D, "elbow_{}_flex": 5 * _D},
     {"spine_mid_flex": 10 * _D, "pelvis_x": 0.04, "spine_upper_twist": -12 * _D}),
    ("up", {"shoulder_{}_abd": 85 * _D, "shoulder_{}_flex": 10 * _D, "elbow_{}_flex": 5 * _D,
            "shoulder_{}_rot": -30 * _D},
     {"spine_mid_bend": -8 * _D, "spine_lower_bend": -6 * _D, "pelvis_y": -0.03}),
    ("side", {"shoulder_{}_abd": -5 * _D, "shoulder_{}_flex": 0.0, "elbow_{}_flex": 5 * _D},
     {"spine_mid_bend": 12 * _D, "spine_lower_bend": 8 * _D, "pelvis_y": 0.05}),
    ("down", {"shoulder_{}_abd": -82 * _D, "shoulder_{}_flex": 55 * _D, "elbow_{}_flex": 5 * _D},
     {"spine_lower_flex": 28 * _D, "spine_mid_flex": 20 * _D, "spine_upper_flex": 15 * _D, "pelvis_tilt": 30 * _D,
      "pelvis_x": -0.10, "pelvis_height": 0.90, "neck_flex": -10 * _D}),
    ("across", {"shoulder_{}_abd": -15 * _D, "shoulder_{}_flex": 98 * _D, "elbow_{}_flex": 10 * _D},
     {"spine_mid_twist": -20 * _D, "spine_upper_twist": -20 * _D, "pelvis_yaw": -10 * _D}),
)


def reach(subject: Subject, feet, *, seconds: float, rate: float, speed: float = 1.0,
          rng: np.random.Generator) -> GeneratedMotion:
    """Reaching with one arm at a time — forward, up, to the side, down to the floor, across the body."""
    prints = footprints(subject, feet, extra_width=0.06, toe_out=rng.uniform(4, 10) * _D)
    neutral = sided(ARMS_DOWN) | {"pelvis_height": 0.99}
    track = KeyTrack(neutral)
    period = 2.4 / speed
    t, k = 0.6, 0
    body_keys = sorted({n for _, _, body in _REACHES for n in body})
    while t + period <= seconds + 1e-9:
        _, arm, body = _REACHES[(k // 2) % len(_REACHES)]
        side = "l" if k % 2 == 0 else "r"
        sgn = 1.0 if side == "l" else -1.0  # mirror lateral bends, shifts and twists for the right arm
        amount = rng.uniform(0.85, 1.0)
        out, hold, back = t + 0.4 * period, t + 0.55 * period, t + period
        neutral_arm = {n.format(side): ARMS_DOWN.get(n, 0.0) for n in arm}
        track.key(t, **neutral_arm)
        track.key(t, **{n: neutral.get(n, 0.0) for n in body_keys})
        pose = {n.format(side): neutral_arm[n.format(side)] + amount * (v - neutral_arm[n.format(side)])
                for n, v in arm.items()}
        lateral = ("bend", "twist", "yaw", "pelvis_y")
        # body values are targets (lateral ones mirrored for the right arm), reached by `amount`
        bpose = {n: neutral.get(n, 0.0) + amount * (v * (sgn if any(s in n for s in lateral) else 1.0)
                                                    - neutral.get(n, 0.0))
                 for n, v in body.items()}
        track.key(out, **pose).key(hold, **pose)
        track.key(out, **bpose).key(hold, **bpose)
        track.key(back, **neutral_arm)
        track.key(back, **{n: neutral.get(n, 0.0) for n in body_keys})
        t, k = back + 0.15 / speed, k + 1
    plan = standing_plan(subject, feet, prints, track, wanders=_sway(rng, 0.5))
    return realize(subject, feet, plan, _frames(seconds, rate), rate=rate)
