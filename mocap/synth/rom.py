"""A range-of-motion (calibration) sequence: every joint through most of its range, one at a time.

It starts standing still for a second (time-scaled with the rest) in the ``human`` rig's ``relaxed``
calibration posture: trunk upright, head level, arms relaxed at the sides, feet flat (what a
calibration takes as known there, see ``retarget.calibration.posture``). Then, with both feet
planted: the neck and head (flexion, side bend, twist), the arms (raise to
the side and overhead, forward and back, horizontal flexion and extension, rotation, elbows with
forearm rotation, wrists, shoulder shrugs), the trunk (forward and back bend, side bends, twist, with
the pelvis tilting, shifting and turning). Then the weight goes onto one foot and the other leg goes
through hip flexion (knee to chest), extension, abduction, adduction, rotation, knee flexion (heel
to buttock), ankle and toe flexion and ankle inversion/eversion; then the other leg. Every pose is
held for an instant (minimum-jerk moves between them), and every key is inside the joint limits.

The sequence takes :data:`NATURAL_SECONDS` at speed 1; an explicit duration time-scales it.
"""

from __future__ import annotations

import numpy as np

from mocap.synth.keytrack import KeyTrack
from mocap.synth.motion_names import DEFAULT_SECONDS
from mocap.synth.plan import GeneratedMotion, realize
from mocap.synth.standing import (
    ARMS_DOWN,
    _frames,
    _sway,
    footprints,
    sided,
    standing_plan,
)
from mocap.synth.subject import Subject

__all__ = ["NATURAL_SECONDS", "rom"]

_D = np.pi / 180.0

#: Length of the sequence at speed 1 (seconds).
NATURAL_SECONDS = DEFAULT_SECONDS["rom"]

#: (time, hip flex, hip abd, hip rot, knee, ankle dorsi, ankle inv, toe) of a lifted leg, times in
#: seconds from lift-off of a 10 s stretch; angles in degrees, mirrored for the right leg by the rig.
_LEG_KEYS = (
    (0.6, 30, 0, 0, 55, 20, 0, 0),       # lift the foot, toes up
    (1.6, 105, 0, 0, 110, 0, 0, 0),      # knee to chest
    (2.6, 30, 0, 0, 60, 0, 0, 0),
    (3.4, -20, 0, 0, 40, 0, 0, 0),       # hip extension
    (4.2, 20, 0, 0, 40, 0, 0, 0),
    (5.0, 20, 40, 0, 40, 0, 0, 0),       # abduction
    (5.8, 35, -20, 0, 50, 0, 0, 0),      # adduction, in front of the standing leg
    (6.4, 40, 0, 35, 80, 0, 0, 0),       # rotation
    (7.0, 40, 0, -35, 80, 0, 0, 0),
    (7.6, 20, 0, 0, 125, 0, 0, 0),       # heel to buttock
    (8.2, 40, 0, 0, 70, -45, 0, -25),    # ankle and toes pointed
    (8.8, 40, 0, 0, 70, 25, 25, 55),     # ankle and toes up, inverted
    (9.0, 40, 0, 0, 70, 0, -18, 0),      # everted
    (9.5, 25, 0, 0, 45, 15, 0, 0),       # back down, toes up
)
_LEG_STRETCH = 10.0  # seconds from lift-off to touch-down at speed 1


def _upper_body(track: KeyTrack, s: float) -> float:
    """Key the neck, arms and trunk segments (times × ``s``); returns the time the trunk is done."""
    d = _D
    def k(t, **v):
        return track.key(t * s, **v)
    def b(t, **v):
        return track.both(t * s, **v)
    # neck and head
    k(1.0, neck_flex=0, head_flex=0)
    k(2.0, neck_flex=40 * d, head_flex=25 * d)
    k(3.0, neck_flex=0, head_flex=0)
    k(4.0, neck_flex=-35 * d, head_flex=-25 * d)
    k(5.0, neck_flex=0, head_flex=0, neck_bend=0, head_bend=0)
    k(5.8, neck_bend=30 * d, head_bend=18 * d)
    k(6.6, neck_bend=0, head_bend=0)
    k(7.4, neck_bend=-30 * d, head_bend=-18 * d)
    k(8.2, neck_bend=0, head_bend=0, head_twist=0)
    k(9.0, head_twist=60 * d)
    k(9.8, head_twist=0)
    k(10.6, head_twist=-60 * d)
    k(11.4, head_twist=0)
    # arms
    b(11.4, **{"shoulder_{}_abd": ARMS_DOWN["shoulder_{}_abd"], "shoulder_{}_flex": 0.0, "shoulder_{}_rot": 0.0,
               "elbow_{}_flex": ARMS_DOWN["elbow_{}_flex"], "forearm_{}_pron": 0.0, "wrist_{}_flex": 0.0})
    b(12.6, **{"shoulder_{}_abd": 88 * d, "elbow_{}_flex": 5 * d})           # overhead, through the side
    b(13.8, **{"shoulder_{}_abd": -84 * d})
    b(14.8, **{"shoulder_{}_flex": 95 * d})                                   # forward raise
    b(15.8, **{"shoulder_{}_flex": -50 * d})                                  # extension
    b(16.6, **{"shoulder_{}_flex": 0.0})
    b(17.4, **{"shoulder_{}_abd": 0.0})                                       # T
    b(18.2, **{"shoulder_{}_flex": 95 * d})                                   # horizontal flexion
    b(19.0, **{"shoulder_{}_flex": -50 * d})                                  # horizontal extension
    b(19.8, **{"shoulder_{}_flex": 0.0, "shoulder_{}_rot": 0.0})
    b(20.6, **{"shoulder_{}_rot": 75 * d})
    b(21.4, **{"shoulder_{}_rot": -75 * d})
    b(22.2, **{"shoulder_{}_rot": 0.0, "elbow_{}_flex": 5 * d, "forearm_{}_pron": 0.0})
    b(23.0, **{"elbow_{}_flex": 140 * d, "forearm_{}_pron": 75 * d})
    b(23.8, **{"forearm_{}_pron": -75 * d})
    b(24.6, **{"elbow_{}_flex": 5 * d, "forearm_{}_pron": 0.0, "wrist_{}_flex": 0.0, "wrist_{}_dev": 0.0})
    b(25.2, **{"wrist_{}_flex": 65 * d, "wrist_{}_dev": 27 * d})
    b(25.8, **{"wrist_{}_flex": -65 * d, "wrist_{}_dev": -22 * d})
    b(26.4, **{"wrist_{}_flex": 0.0, "wrist_{}_dev": 0.0, "clavicle_{}_elev": 0.0, "clavicle_{}_prot": 0.0})
    b(27.0, **{"clavicle_{}_elev": 27 * d, "clavicle_{}_prot": 22 * d})      # shrug forward
    b(27.6, **{"clavicle_{}_elev": -20 * d, "clavicle_{}_prot": -18 * d})    # down and back
    b(28.2, **{"clavicle_{}_elev": 0.0, "clavicle_{}_prot": 0.0})
    b(29.0, **{"shoulder_{}_abd": ARMS_DOWN["shoulder_{}_abd"], "shoulder_{}_flex": ARMS_DOWN["shoulder_{}_flex"],
               "elbow_{}_flex": ARMS_DOWN["elbow_{}_flex"]})
    # trunk and pelvis
    zero = {"spine_lower_flex": 0, "spine_mid_flex": 0, "spine_upper_flex": 0, "spine_lower_bend": 0,
                "spine_mid_bend": 0, "spine_upper_bend": 0, "spine_mid_twist": 0, "spine_upper_twist": 0,
                "pelvis_tilt": 0, "pelvis_yaw": 0, "pelvis_x": 0, "pelvis_y": 0, "pelvis_height": 0.99, "neck_flex": 0}
    k(29.0, **zero)
    k(30.2, spine_lower_flex=40 * d, spine_mid_flex=27 * d, spine_upper_flex=27 * d, pelvis_tilt=35 * d,
      pelvis_x=-0.12, pelvis_height=0.97, neck_flex=-10 * d)                 # forward bend
    k(31.4, **zero)
    k(32.4, spine_lower_flex=-27 * d, spine_mid_flex=-18 * d, spine_upper_flex=-18 * d, pelvis_tilt=-8 * d,
      pelvis_x=0.05)                                                          # back bend
    k(33.4, **zero)
    k(34.2, spine_lower_bend=27 * d, spine_mid_bend=18 * d, spine_upper_bend=18 * d, pelvis_y=-0.04)
    k(35.0, **zero)
    k(35.8, spine_lower_bend=-27 * d, spine_mid_bend=-18 * d, spine_upper_bend=-18 * d, pelvis_y=0.04)
    k(36.6, **zero)
    k(37.4, spine_mid_twist=27 * d, spine_upper_twist=27 * d, pelvis_yaw=25 * d)
    k(38.2, **zero)
    k(39.0, spine_mid_twist=-27 * d, spine_upper_twist=-27 * d, pelvis_yaw=-25 * d)
    k(39.8, **zero)
    return 39.8


def rom(subject: Subject, feet, *, seconds: float, rate: float, speed: float = 1.0,
        rng: np.random.Generator) -> GeneratedMotion:
    """The range-of-motion sequence, time-scaled to ``seconds``."""
    s = seconds / NATURAL_SECONDS
    prints = footprints(subject, feet, extra_width=0.04, toe_out=rng.uniform(3, 7) * _D)
    track = KeyTrack(sided(ARMS_DOWN) | {"pelvis_height": 0.99})
    t_leg = _upper_body(track, s) + 0.6
    centre = np.mean([p.xy[1] for p in prints])
    stretches = []
    toe_tracks = [KeyTrack(), KeyTrack()]
    for side in (0, 1):
        stance = 1 - side
        shift = 0.8 * (prints[stance].xy[1] - centre)  # over the standing foot
        lift = t_leg + 0.8
        down = lift + _LEG_STRETCH
        track.key(t_leg * s, pelvis_y=0.0, pelvis_list=0.0)
        track.key(lift * s, pelvis_y=shift, pelvis_list=(3 if side == 0 else -3) * _D)
        track.key(down * s, pelvis_y=shift, pelvis_list=(3 if side == 0 else -3) * _D)
        track.key((down + 0.8) * s, pelvis_y=0.0, pelvis_list=0.0)
        stretches.append((lift * s, down * s))
        for key in _LEG_KEYS:
            toe_tracks[side].key((lift + key[0]) * s, toe=key[7] * _D)
        toe_tracks[side].key(down * s - 1e-6, toe=0.0)
        t_leg = down + 1.6
    sig = np.array([k[0] / _LEG_STRETCH for k in _LEG_KEYS])
    vals = np.array([[k[1], k[2], k[3], k[4], k[5], k[6]] for k in _LEG_KEYS], dtype=float) * _D
    keys = (sig, vals)

    def free(t: np.ndarray) -> np.ndarray:
        out = np.zeros((t.size, 2), dtype=bool)
        for i, (a, b) in enumerate(stretches):
            out[:, i] = (t >= a) & (t < b)
        return out

    def toe(t: np.ndarray, side: int) -> np.ndarray:
        return feet[side].toe_flat + toe_tracks[side].value("toe", t)

    plan = standing_plan(subject, feet, prints, track, wanders=_sway(rng, 0.3), free=free, toe=toe,
                         swing_keys=(keys, keys), rest_at_keys=True)
    return realize(subject, feet, plan, _frames(seconds, rate), rate=rate, clearance=0.01)
