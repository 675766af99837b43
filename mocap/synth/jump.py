"""Vertical countermovement jumps: dip, push off onto the toes, fly, land on the forefoot, recover.

The pelvis follows a C¹ height curve: a minimum-jerk dip, a Hermite push that leaves the floor at
the highest pelvis the extended legs allow (heels raised, rolling about the toe joints) with the
take-off speed of the requested jump height, a ballistic flight (g = 9.81 m/s²), and a Hermite
landing that absorbs the landing speed. During the flight the legs are bridged in joint space
(braking just after take-off, tucked a little at the top) between the solved take-off and landing
poses; the legs reach the landing pose at rest, so touch-down is an impact, as in a real landing.
"""

from __future__ import annotations

import numpy as np

from mocap.synth.curves import hermite, minimum_jerk
from mocap.synth.keytrack import KeyTrack
from mocap.synth.plan import GeneratedMotion, realize
from mocap.synth.standing import (
    ARMS_DOWN,
    _frames,
    _sway,
    crouch,
    footprints,
    sided,
    standing_plan,
)
from mocap.synth.subject import Subject

__all__ = ["GRAVITY", "jump"]

GRAVITY = 9.81
_D = np.pi / 180.0
_REACH = 0.99


def jump(subject: Subject, feet, *, seconds: float, rate: float, speed: float = 1.0,
         rng: np.random.Generator) -> GeneratedMotion:
    """Repeated vertical jumps of 20–30 cm on the spot, with a stand before, between and after.

    The dip and the landing crouch come from the subject's leg geometry; if an ankle would reach its
    dorsiflexion limit the crouches are made more upright and the jump is planned again.
    """
    sk = subject.skeleton
    dorsi = np.array([f.leg_dofs[4] for f in feet])
    state = rng.bit_generator.state
    lean = 14 * _D
    for _ in range(4):
        rng.bit_generator.state = state  # the same jumps, only more upright
        g = _jump_once(subject, feet, seconds=seconds, rate=rate, speed=speed, rng=rng, lean=lean)
        if np.nanmax(g.foot_residual, initial=0.0) < 1e-6 and not (g.q[:, dorsi] > sk.upper[dorsi] - 1e-6).any():
            break
        lean -= 4 * _D
    return g


def _timeline(subject: Subject, feet, prints, rng: np.random.Generator, *, seconds: float, slow: float,
              lean: float, z_to: float, z_td: float) -> list[tuple]:
    """The jumps' events: per jump ``(t0, t_down, t_off, t_land, t_abs, t_up, (v0, v_td), dip, land)``
    (times in s, take-off and touch-down speeds in m/s, the dip and landing crouches)."""
    events: list[tuple] = []
    t = 0.6 * slow
    while True:
        h = rng.uniform(0.2, 0.3)
        v0 = float(np.sqrt(2 * GRAVITY * h))
        v_td = float(np.sqrt(v0 * v0 + 2 * GRAVITY * (z_to - z_td)))  # speed at touch-down
        flight = (v0 + v_td) / GRAVITY
        d_down, d_push, d_abs, d_up = 0.55 * slow, 0.3 * slow ** 0.5, 0.35 * slow ** 0.5, 0.7 * slow
        total = d_down + d_push + flight + d_abs + d_up
        if t + total + 0.3 * slow > seconds and events:
            break
        t_down = t + d_down
        t_off = t_down + d_push
        t_land = t_off + flight
        t_abs = t_land + d_abs
        t_up = t_abs + d_up
        dip = crouch(subject, feet, prints, thigh=rng.uniform(40, 50) * _D, lean=lean)
        land = crouch(subject, feet, prints, thigh=rng.uniform(45, 55) * _D, lean=lean)
        events.append((t, t_down, t_off, t_land, t_abs, t_up, (v0, v_td), dip, land))
        t = t_up + rng.uniform(0.4, 0.8) * slow
        if t > seconds:
            break

    return events


def _body_track(events: list[tuple]) -> KeyTrack:
    """Keys of the trunk, head and arms over the jumps (arms swing back in the dip, up at take-off)."""
    track = KeyTrack(sided(ARMS_DOWN))
    upright = {"pelvis_x": 0.0, "pelvis_tilt": 0.0, "spine_lower_flex": 0.0, "spine_mid_flex": 0.0, "neck_flex": 0.0}
    for (t0, t_down, t_off, t_land, t_abs, t_up, _v, dip, land) in events:
        track.key(t0, **upright)
        track.key(t_down, pelvis_x=dip[1], pelvis_tilt=30 * _D, spine_lower_flex=10 * _D, spine_mid_flex=8 * _D,
                  neck_flex=-25 * _D)
        track.key(t_off, pelvis_x=0.0, pelvis_tilt=4 * _D, spine_lower_flex=0.0, spine_mid_flex=0.0, neck_flex=-4 * _D)
        track.key(t_land, pelvis_x=0.0, pelvis_tilt=8 * _D, spine_lower_flex=2 * _D, spine_mid_flex=2 * _D,
                  neck_flex=-6 * _D)
        # the hips go back early in the landing, so the knees do not shoot forward over the toes
        t_mid = t_land + 0.35 * (t_abs - t_land)
        track.key(t_mid, pelvis_x=0.8 * land[1], pelvis_tilt=18 * _D)
        track.key(t_abs, pelvis_x=land[1], pelvis_tilt=24 * _D, spine_lower_flex=8 * _D, spine_mid_flex=6 * _D,
                  neck_flex=-20 * _D)
        track.key(t_up, **upright)
        track.both(t0, **{"shoulder_{}_flex": 4 * _D, "elbow_{}_flex": 12 * _D})
        track.both(t_down, **{"shoulder_{}_flex": -45 * _D, "elbow_{}_flex": 15 * _D})
        track.both(t_off, **{"shoulder_{}_flex": 95 * _D, "elbow_{}_flex": 10 * _D})
        track.both(t_land, **{"shoulder_{}_flex": 70 * _D, "elbow_{}_flex": 15 * _D})
        track.both(t_abs, **{"shoulder_{}_flex": 40 * _D, "elbow_{}_flex": 20 * _D})
        track.both(t_up, **{"shoulder_{}_flex": 4 * _D, "elbow_{}_flex": 12 * _D})
    return track


def _jump_once(subject: Subject, feet, *, seconds: float, rate: float, speed: float, rng: np.random.Generator,
               lean: float) -> GeneratedMotion:
    sk = subject.skeleton
    z_stand = float(sk.offsets[sk.roots[0], 2])
    prints = footprints(subject, feet, extra_width=0.04, toe_out=rng.uniform(4, 8) * _D)
    push_pitch = 35 * _D
    land_pitch = 22 * _D
    # the highest pelvis at take-off: legs at `_REACH` of their length, heels raised by `push_pitch`
    hip_dy = abs(prints[0].xy[1] - sk.offsets[feet[0].hip, 1])

    def reach_height(pitch: float, reach: float) -> float:
        """Pelvis height at which the legs, at ``reach`` of their length, put the raised feet on the floor."""
        ankle, _ = prints[0].pose(np.array([-pitch]))
        L = reach * feet[0].reach
        return float(ankle[0, 2] + np.sqrt(L * L - hip_dy ** 2) - sk.offsets[feet[0].hip, 2])

    z_to = reach_height(push_pitch, _REACH) - 0.004
    z_td = reach_height(land_pitch, 0.975)  # touch-down with the knees a little flexed
    z_top = 0.99 * z_stand
    slow = 1.0 / speed

    events = _timeline(subject, feet, prints, rng, seconds=seconds, slow=slow, lean=lean, z_to=z_to, z_td=z_td)

    def pelvis_z(tt: np.ndarray) -> np.ndarray:
        z = np.full(tt.shape, z_top)
        for (t0, t_down, t_off, t_land, t_abs, t_up, (v0, v_td), dip, land) in events:
            z_low, z_land = dip[0] * z_stand, land[0] * z_stand
            m = (tt >= t0) & (tt < t_down)
            z[m] = z_top + (z_low - z_top) * minimum_jerk((tt[m] - t0) / (t_down - t0))
            m = (tt >= t_down) & (tt < t_off)
            span = t_off - t_down
            z[m] = hermite((tt[m] - t_down) / span, z_low, 0.0, z_to, v0 * span)
            m = (tt >= t_off) & (tt < t_land)
            tau = tt[m] - t_off
            z[m] = z_to + v0 * tau - 0.5 * GRAVITY * tau ** 2
            m = (tt >= t_land) & (tt < t_abs)
            span = t_abs - t_land
            z[m] = hermite((tt[m] - t_land) / span, z_td, -v_td * span, z_land, 0.0)
            m = (tt >= t_abs) & (tt < t_up)
            z[m] = z_land + (z_top - z_land) * minimum_jerk((tt[m] - t_abs) / (t_up - t_abs))
        return z

    lever = float(np.linalg.norm(feet[0].toe_joint))  # ankle to toe joint: how far a heel rise lifts the ankle

    def rise_power(e) -> tuple[float, float]:
        """Exponents of the heel rise ``u^k`` and heel drop ``(1 − u)^k``: at take-off and touch-down the
        ankle moves up or down as fast as the pelvis, so the knees do not have to."""
        (t0, t_down, t_off, t_land, t_abs, t_up, (v0, v_td), *_rest) = e
        rise = t_down + 0.4 * (t_off - t_down)
        settle = t_land + 0.4 * (t_abs - t_land)
        k_up = max(2.0, v0 * (t_off - rise) / (push_pitch * lever))
        k_down = max(2.0, v_td * (settle - t_land) / (land_pitch * lever))
        return k_up, k_down

    def heel_pitch(tt: np.ndarray) -> np.ndarray:
        pitch = np.zeros(tt.shape)
        for e in events:
            (t0, t_down, t_off, t_land, t_abs, *_rest) = e
            k_up, k_down = rise_power(e)
            rise = t_down + 0.4 * (t_off - t_down)
            m = (tt >= rise) & (tt < t_off)
            pitch[m] = -push_pitch * ((tt[m] - rise) / (t_off - rise)) ** k_up  # fastest at take-off
            m = (tt >= t_off) & (tt < t_land)
            pitch[m] = -push_pitch
            settle = t_land + 0.4 * (t_abs - t_land)
            m = (tt >= t_land) & (tt < settle)
            pitch[m] = -land_pitch * (1.0 - (tt[m] - t_land) / (settle - t_land)) ** k_down  # fastest at touch-down
        return pitch

    def free(tt: np.ndarray) -> np.ndarray:
        out = np.zeros((tt.size, 2), dtype=bool)
        for (_t0, _t_down, t_off, t_land, *_rest) in events:
            out[(tt >= t_off) & (tt < t_land)] = True
        return out

    def toe(tt: np.ndarray, side: int) -> np.ndarray:
        """In flight the toes go from their push-off angle to their landing angle (C¹ at both ends)."""
        out = np.full(tt.shape, feet[side].toe_flat + push_pitch)
        for e in events:
            (t0, t_down, t_off, t_land, t_abs, *_rest) = e
            k_up, k_down = rise_power(e)
            m = (tt >= t_off) & (tt < t_land)
            span = t_land - t_off
            rise = t_down + 0.4 * (t_off - t_down)
            settle = t_land + 0.4 * (t_abs - t_land)
            rate_off = k_up * push_pitch / (t_off - rise)  # the toes' rates at take-off and touch-down
            rate_td = k_down * land_pitch / (settle - t_land)  # (they stay flat on the floor)
            # the toes stop curling within 20 ms of take-off, then go to their landing angle, where they
            # arrive at rest (the landing is an impact)
            brake = min(0.02 / span, 0.2)
            u = (tt[m] - t_off) / span
            stop = feet[side].toe_flat + push_pitch + brake * span * rate_off / 2.0
            early = u < brake
            out[m] = np.where(early, hermite(u / brake, feet[side].toe_flat + push_pitch, rate_off * span * brake,
                                             stop, 0.0),
                              hermite((u - brake) / (1 - brake), stop, 0.0, feet[side].toe_flat + land_pitch, 0.0))
            del rate_td
        return out

    track = _body_track(events)
    nan = np.nan
    # just after take-off the extending joints brake (a few degrees further on), then the legs tuck
    tuck = (np.array([0.1, 0.5]),
            np.array([[-6 * _D, nan, nan, -10 * _D, -8 * _D, nan], [30 * _D, nan, nan, 45 * _D, -15 * _D, nan]]),
            np.array([True, False]))
    plan = standing_plan(subject, feet, prints, track, wanders=_sway(rng, 0.4), pelvis_z=pelvis_z,
                         heel_pitch=heel_pitch, free=free, toe=toe, swing_keys=(tuck, tuck), land_at_rest=True)
    return realize(subject, feet, plan, _frames(seconds, rate), rate=rate, reach=0.995, clearance=0.01)
