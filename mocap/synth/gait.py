"""Walking and running: footprints, rolling feet, a swinging leg, and a body that rides on them.

Each leg follows a gait cycle in phase ``s ∈ [0, 1)`` from its heel strike:

* **heel rocker** ``[0, heel_rocker)``: the foot lands toes-up and rolls about the heel sole site
  (which stays put) until it is flat;
* **flat** ``[heel_rocker, heel_off)``: the foot is planted, both sole sites at z = 0 — this is
  the *contact* the truth reports;
* **forefoot rocker** ``[heel_off, stance)``: the heel rises, the foot rolls about the toe joint
  while the toes stay flat on the floor;
* **swing** ``[stance, 1)``: the leg is bridged in joint space from the toe-off pose to the next heel
  strike one stride ahead (C¹ at both ends), folded in mid swing, and folded further until no foot
  point comes within ``clearance`` of the floor (:func:`mocap.synth.plan.realize`).

The left leg leads the right by half a cycle. The pelvis moves forward at constant mean speed,
bobs, sways toward the stance leg, rotates, lists and tilts with the phase; the trunk counter-rotates
and the arms swing against the legs. Stance legs are solved by IK, so the feet follow their planned
poses exactly (:mod:`mocap.synth.leg_ik`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import numpy.typing as npt

from mocap.synth.curves import hermite, wander
from mocap.synth.foot import Foot
from mocap.synth.leg_ik import FootTarget
from mocap.synth.plan import GeneratedMotion, PlanFrames, Poser, realize
from mocap.synth.subject import Subject

__all__ = ["GaitParams", "gait", "gait_params"]

_DEG = np.pi / 180.0


@dataclass(frozen=True)
class GaitParams:
    """Parameters of a gait (SI units, radians; phases are fractions of the stride)."""

    running: bool
    speed: float  # m/s
    period: float  # s per stride (two steps)
    heel_rocker: float
    heel_off: float
    stance: float
    hip_over_ankle: float  # phase at which the hip passes over the flat foot's ankle
    strike_pitch: float  # toes-up pitch at heel strike
    strike_roll: float  # pitch rate at heel strike, in strike_pitch per heel-rocker duration
    push_pitch: float  # heels-up pitch at toe-off (positive)
    step_width: float  # m between the ankle centres
    toe_out: float  # foot yaw outward
    clearance: float  # m, lowest foot point in mid swing
    reach: float  # largest hip–ankle distance of the stance leg / (thigh + shank)
    smoothing: float  # s, how gently the pelvis dips where a leg would not reach
    swing_keys: tuple[tuple[float, float, float, float], ...]  # (σ, hip flex, knee, ankle dorsi) in swing
    pelvis_height: float  # fraction of standing pelvis height, mean
    pelvis_bob: float  # fraction, amplitude (highest over the foot for walking, lowest for running)
    pelvis_sway: float  # m toward the stance foot
    pelvis_surge: float  # m forward/back per step
    pelvis_yaw: float
    pelvis_list: float
    pelvis_tilt: float
    pelvis_tilt_osc: float
    trunk_lean: float
    arm_abduction: float
    arm_swing: float
    arm_offset: float
    elbow: float
    elbow_swing: float

    @property
    def stride(self) -> float:
        return self.speed * self.period


def gait_params(running: bool, *, speed: float = 1.0, leg_scale: float = 1.0,
                rng: np.random.Generator | None = None) -> GaitParams:
    """Typical walking or running parameters for a tempo factor and a leg length relative to the rig.

    With ``rng``, stride time, step width, toe-out, arm swing and foot pitches vary by a few percent.
    """
    g = np.sqrt(leg_scale)  # dynamic similarity: speeds and periods scale with √(leg length)
    if running:
        p = GaitParams(
            running=True, speed=3.0 * speed * g, period=0.72 * g / speed ** 0.35,
            heel_rocker=0.04, heel_off=0.12, stance=0.36, hip_over_ankle=0.14,
            strike_pitch=9 * _DEG, strike_roll=0.7, push_pitch=40 * _DEG, step_width=0.07, toe_out=5 * _DEG,
            clearance=0.02, reach=0.985, smoothing=0.03,
            swing_keys=((0.4, 30 * _DEG, 100 * _DEG, -5 * _DEG), (0.75, 50 * _DEG, 55 * _DEG, 2 * _DEG)),
            pelvis_height=0.945, pelvis_bob=0.03, pelvis_sway=0.008, pelvis_surge=0.005,
            pelvis_yaw=6 * _DEG, pelvis_list=3 * _DEG, pelvis_tilt=9 * _DEG, pelvis_tilt_osc=1.5 * _DEG,
            trunk_lean=4 * _DEG, arm_abduction=-76 * _DEG, arm_swing=30 * _DEG, arm_offset=8 * _DEG,
            elbow=80 * _DEG, elbow_swing=12 * _DEG)
    else:
        p = GaitParams(
            running=False, speed=1.25 * speed * g, period=1.06 * g / speed ** 0.5,
            heel_rocker=0.08, heel_off=0.32, stance=0.62, hip_over_ankle=0.27,
            strike_pitch=17 * _DEG, strike_roll=0.7, push_pitch=50 * _DEG, step_width=0.11, toe_out=5 * _DEG,
            clearance=0.015, reach=0.995, smoothing=0.06,
            swing_keys=((0.25, 15 * _DEG, 62 * _DEG, 0.0), (0.5, 27 * _DEG, 58 * _DEG, 8 * _DEG),
                        (0.78, 33 * _DEG, 22 * _DEG, 4 * _DEG)),
            pelvis_height=0.975, pelvis_bob=0.018, pelvis_sway=0.022, pelvis_surge=0.01,
            pelvis_yaw=4 * _DEG, pelvis_list=4 * _DEG, pelvis_tilt=4 * _DEG, pelvis_tilt_osc=1.5 * _DEG,
            trunk_lean=2 * _DEG, arm_abduction=-84 * _DEG, arm_swing=20 * _DEG, arm_offset=4 * _DEG,
            elbow=18 * _DEG, elbow_swing=12 * _DEG)
    # heel-off when the hip is a set distance past the ankle (longer strides lift the heel earlier),
    # and a stronger push-off at higher speeds; running stance time stays nearly constant with speed
    if running:
        k = speed ** -0.75
        p = replace(p, heel_rocker=p.heel_rocker * k, stance=p.stance * k, hip_over_ankle=p.hip_over_ankle * k)
        p = replace(p, heel_off=min(p.hip_over_ankle + 0.015 * leg_scale / p.stride, p.stance - 0.12 * k),
                    push_pitch=min(42 * _DEG + 12 * _DEG * (speed - 1.0), 55 * _DEG))
    else:
        p = replace(p, heel_off=min(p.hip_over_ankle + 0.03 * leg_scale / p.stride, p.stance - 0.2),
                    push_pitch=min(52 * _DEG + 10 * _DEG * (speed - 1.0), 56 * _DEG))
    if rng is None:
        return p
    def jit(v, rel):
        return v * (1.0 + rng.uniform(-rel, rel))
    return replace(p, period=jit(p.period, 0.03), step_width=jit(p.step_width, 0.15),
                   toe_out=p.toe_out + rng.uniform(-2, 2) * _DEG, arm_swing=jit(p.arm_swing, 0.15),
                   strike_pitch=jit(p.strike_pitch, 0.1), push_pitch=jit(p.push_pitch, 0.08),
                   pelvis_yaw=jit(p.pelvis_yaw, 0.2), pelvis_list=jit(p.pelvis_list, 0.2))


class _LegPlan:
    """The planned foot of one leg over the gait cycle (closed forms, vectorised over frames)."""

    def __init__(self, foot: Foot, p: GaitParams, track_y: float):
        self.foot, self.p = foot, p
        self.yaw = foot.sign * p.toe_out
        self.R_flat = foot.rotation(self.yaw, 0.0)
        self.h = foot.flat_ankle_height()
        self.track_y = track_y

    def _flat_ankle(self, X: npt.ArrayLike) -> np.ndarray:
        x = np.asarray(X, dtype=float)
        return np.stack([x, np.full_like(x, self.track_y), np.full_like(x, self.h)], axis=-1)

    def heel_rocker(self, u: np.ndarray, X: np.ndarray):
        """Ankle, pitch, toe angle for heel-rocker progress ``u ∈ [0, 1]`` on the footprint at ``X``."""
        p, f = self.p, self.foot
        # lands with the toes up already rolling down (at `strike_roll` × the mean rate) and comes to
        # rest flat: C¹ with the swing and with the flat phase
        pitch = hermite(u, p.strike_pitch, -p.strike_roll * p.strike_pitch, 0.0, 0.0)
        R = f.rotation(np.full_like(u, self.yaw), pitch)
        pivot = self._flat_ankle(X) + self.R_flat @ f.heel
        return f.ankle_from_pivot(pivot, f.heel, R), pitch, np.full_like(u, f.toe_flat)

    def forefoot_rocker(self, u: np.ndarray, X: np.ndarray):
        """Ankle, pitch, toe angle for forefoot-rocker progress ``u ∈ [0, 1]``: the toes stay flat."""
        p, f = self.p, self.foot
        # the heel leaves the floor gently and rises fastest at toe-off
        pitch = -p.push_pitch * u * u * (2.0 - u)
        R = f.rotation(np.full_like(u, self.yaw), pitch)
        pivot = self._flat_ankle(X) + self.R_flat @ f.toe_joint
        return f.ankle_from_pivot(pivot, f.toe_joint, R), pitch, f.toe_flat - pitch

    def swing_toe(self, sigma: np.ndarray) -> np.ndarray:
        """Toe angle in the swing: relaxes from push-off back to flat in the first 60 % (C¹ at toe-off)."""
        p, f = self.p, self.foot
        d_ff = p.stance - p.heel_off
        t_to = f.toe_flat + p.push_pitch
        slope_to = p.push_pitch * (1.0 - p.stance) / d_ff  # d toe / d sigma at toe-off
        v = np.clip(sigma / 0.6, 0.0, 1.0)
        return np.where(sigma < 0.6, hermite(v, t_to, slope_to * 0.6, f.toe_flat, 0.0), f.toe_flat)

    def evaluate(self, u: np.ndarray, footprint_x):
        """The leg's plan over frames.

        ``u (F,)`` is the leg's cycle coordinate (cycle index + phase); ``footprint_x(k)`` the flat ankle
        x of cycle k. Returns ankle ``(F, 3)`` and rotation ``(F, 3, 3)`` (meaningful in stance), toe
        angle ``(F,)``, site contacts ``(F, 3)`` (heel, ball, toe tip), flat ``(F,)`` and swing ``(F,)``.
        """
        p = self.p
        k = np.floor(u)
        s = u - k
        X = footprint_x(k)
        F = u.shape[0]
        ankle = np.tile(self._flat_ankle(0.0), (F, 1))
        pitch = np.zeros(F)
        toe = np.full(F, self.foot.toe_flat)
        hr = s < p.heel_rocker
        fl = (s >= p.heel_rocker) & (s < p.heel_off)
        ff = (s >= p.heel_off) & (s < p.stance)
        sw = s >= p.stance
        if hr.any():
            ankle[hr], pitch[hr], toe[hr] = self.heel_rocker(s[hr] / p.heel_rocker, X[hr])
        if fl.any():
            ankle[fl] = self._flat_ankle(X[fl])
        if ff.any():
            ankle[ff], pitch[ff], toe[ff] = self.forefoot_rocker((s[ff] - p.heel_off) / (p.stance - p.heel_off), X[ff])
        if sw.any():
            toe[sw] = self.swing_toe((s[sw] - p.stance) / (1.0 - p.stance))
        R = self.foot.rotation(np.full(F, self.yaw), pitch)
        sites = np.stack([hr | fl, fl, fl | ff], axis=1)
        return ankle, R, toe, sites, fl, sw


def gait(subject: Subject, feet: tuple[Foot, Foot], *, running: bool, seconds: float, rate: float,
         speed: float = 1.0, rng: np.random.Generator) -> GeneratedMotion:
    """A straight walk or run along +X through the origin (the middle frame is at x ≈ 0).

    If a stance leg cannot follow its foot (an unusual subject — long thigh, short shank — whose
    ankle would dorsiflex beyond its limit), the heel rises earlier and further, the pelvis rides
    higher, and the gait is planned again.
    """
    sk = subject.skeleton
    z_stand = float(sk.offsets[sk.roots[0], 2])  # pelvis height of the rest pose (soles on the floor)
    p = gait_params(running, speed=speed, leg_scale=z_stand / 0.93, rng=rng)
    phase0 = rng.uniform(0.0, 1.0)
    w = _gait_wander(rng)
    dorsi = np.concatenate([f.leg_dofs[4:5] for f in feet])
    toe_upper = min(float(sk.upper[f.toe_dof]) for f in feet)
    for _ in range(4):
        g = _gait_once(subject, feet, p, phase0, w, seconds=seconds, rate=rate)
        stance = ~np.isnan(g.foot_residual)
        near_limit = (g.q[:, dorsi] > sk.upper[dorsi] - 1e-6) & stance
        if np.nanmax(g.foot_residual, initial=0.0) < 1e-6 and not near_limit.any():
            break
        # heel off earlier and higher; a higher pelvis and so a straighter knee (less shank lean)
        p = replace(p, heel_off=max(p.hip_over_ankle + 0.01, p.heel_off - 0.03),
                    push_pitch=min(p.push_pitch + 5 * _DEG, toe_upper - 4 * _DEG),
                    pelvis_height=min(p.pelvis_height + 0.015, 1.0 - p.pelvis_bob))
    return g


def _gait_wander(rng: np.random.Generator) -> dict:
    """The random wander curves of the upper body (drawn once, so that every plan evaluation agrees)."""
    deg = _DEG
    w = {name: wander(rng, amplitude=a * deg, period=per) for name, a, per in (
        ("yaw", 1.0, 4.0), ("lean", 0.7, 3.0), ("neck", 2.0, 3.0), ("head_twist", 4.0, 2.5),
        ("head_bend", 1.5, 3.0), ("abd_l", 1.5, 3.0), ("abd_r", 1.5, 3.0), ("rot_l", 2.0, 4.0),
        ("rot_r", 2.0, 4.0), ("pron_l", 3.0, 4.0), ("pron_r", 3.0, 4.0), ("wrist_l", 3.0, 3.0),
        ("wrist_r", 3.0, 3.0))}
    w["amp_l"] = wander(rng, amplitude=0.1, period=5.0)
    w["amp_r"] = wander(rng, amplitude=0.1, period=5.0)
    return w


def _gait_once(subject: Subject, feet: tuple[Foot, Foot], p: GaitParams, phase0: float, w: dict, *,
               seconds: float, rate: float) -> GeneratedMotion:
    sk = subject.skeleton
    root = sk.roots[0]
    z_stand = float(sk.offsets[root, 2])
    n = int(round(seconds * rate)) + 1
    pad = int(np.ceil(p.period * rate)) + 2  # a cycle on each side: every swing has both ends
    times = np.arange(-pad, n + pad) / rate
    T, v = p.period, p.speed
    t_mid = (n - 1) / rate / 2.0
    plans = [_LegPlan(foot, p, foot.sign * p.step_width / 2.0) for foot in feet]
    # key poses of the swing: hip flexion, knee, ankle dorsiflexion (hip abduction/rotation and ankle
    # inversion are bridged between the ends without keys)
    nan = np.nan
    keys = (np.array([k[0] for k in p.swing_keys]),
            np.array([[k[1], nan, nan, k[2], k[3], nan] for k in p.swing_keys]))
    leg_offsets = (0.0, 0.5)  # the right leg is half a cycle behind the left
    deg = _DEG

    def plan(t: np.ndarray) -> PlanFrames:
        F = t.size
        pose = Poser(sk, F)
        phi = np.mod(t / T + phase0, 1.0)  # left-leg phase
        c = 2.0 * np.pi * (phi - p.hip_over_ankle)
        # --- pelvis ------------------------------------------------------------------------------
        pose.set("pelvis_tx", v * (t - t_mid) + p.pelvis_surge * np.sin(2.0 * c) - sk.offsets[root, 0])
        pose.set("pelvis_ty", p.pelvis_sway * np.cos(c) - sk.offsets[root, 1])
        sign = -1.0 if p.running else 1.0  # walking rides highest over the foot, running lowest
        z = z_stand * (p.pelvis_height + sign * p.pelvis_bob * np.cos(2.0 * c))
        yaw = -p.pelvis_yaw * np.cos(2.0 * np.pi * phi)
        pose.set("pelvis_yaw", yaw + w["yaw"](t))
        pose.set("pelvis_list", p.pelvis_list * np.cos(c + 0.6))
        tilt = p.pelvis_tilt + p.pelvis_tilt_osc * np.cos(2.0 * c)
        pose.set("pelvis_tilt", tilt)
        # --- trunk and head --------------------------------------------------------------------------
        lean = p.trunk_lean + w["lean"](t)
        pose.set("spine_lower_flex", 0.5 * lean)
        pose.set("spine_mid_flex", 0.3 * lean)
        pose.set("spine_upper_flex", 0.2 * lean)
        pose.set("spine_mid_twist", -0.5 * yaw)
        pose.set("spine_upper_twist", -0.6 * yaw)
        pose.set("spine_lower_bend", -0.4 * pose.get("pelvis_list"))
        pose.set("spine_mid_bend", -0.3 * pose.get("pelvis_list"))
        level = -(tilt + lean)
        pose.set("neck_flex", 0.5 * level + w["neck"](t))
        pose.set("head_flex", 0.5 * level)
        pose.set("head_twist", 0.1 * yaw + w["head_twist"](t))
        pose.set("head_bend", w["head_bend"](t))
        # --- arms swing against the legs -----------------------------------------------------------
        for side, off in (("l", 0.0), ("r", 0.5)):
            swing = -np.cos(2.0 * np.pi * (phi - off))  # −1 when this side's heel strikes (its arm is back)
            pose.set(f"shoulder_{side}_abd", p.arm_abduction + w[f"abd_{side}"](t))
            pose.set(f"shoulder_{side}_flex", p.arm_offset + p.arm_swing * (1.0 + w[f"amp_{side}"](t)) * swing)
            pose.set(f"shoulder_{side}_rot", 8 * deg + w[f"rot_{side}"](t))
            pose.set(f"elbow_{side}_flex", p.elbow + p.elbow_swing * (1.0 + swing) / 2.0)
            pose.set(f"forearm_{side}_pron", 20 * deg + w[f"pron_{side}"](t))
            pose.set(f"wrist_{side}_flex", 5 * deg + w[f"wrist_{side}"](t))
            pose.set(f"clavicle_{side}_prot", 2 * deg * swing)
        # --- feet ----------------------------------------------------------------------------------
        targets = []
        contacts = np.zeros((F, 2), dtype=bool)
        site_contacts = np.zeros((F, 6), dtype=bool)
        for i, (foot, leg, off) in enumerate(zip(feet, plans, leg_offsets)):
            u = t / T + phase0 - off

            def footprint_x(k, off=off):
                # the hip passes over this footprint's ankle at phase hip_over_ankle of cycle k
                return v * ((k + p.hip_over_ankle - phase0 + off) * T - t_mid)

            ankle, R, toe, sites, flat, swing = leg.evaluate(u, footprint_x)
            targets.append(FootTarget(~swing, ankle, R, swing))
            pose.q[:, foot.toe_dof] = toe
            contacts[:, i] = flat
            site_contacts[:, 3 * i:3 * i + 3] = sites
        pose.clip()
        return PlanFrames(pose.q, z, tuple(targets), contacts, site_contacts, (keys, keys))

    def free_mask(t: np.ndarray) -> np.ndarray:
        return np.stack([np.mod(t / T + phase0 - off, 1.0) >= p.stance for off in leg_offsets], axis=1)

    plan.free_mask = free_mask  # type: ignore[attr-defined]
    return realize(subject, feet, plan, times, rate=rate, clearance=p.clearance, reach=p.reach,
                   smoothing_s=p.smoothing, crop=slice(pad, pad + n))
