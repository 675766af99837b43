"""Regenerate the built-in rig data files in mocap/rigs/ (run: python tools/make_rigs.py).

The rigs are data (JSON) so users can read, copy and edit them
this script is only how the numbers
were laid out, with the anatomy written once per side and mirrored. Conventions: docs/CONVENTIONS.md.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

OUT = Path(__file__).resolve().parents[1] / "mocap" / "rigs"


def rot(name, axis, lo, hi):
    return {"name": name, "type": "rotation", "axis": axis, "limits_deg": [lo, hi]}


def trans(name, axis, lo=None, hi=None):
    return {"name": name, "type": "translation", "axis": axis, "limits": [lo, hi]}


def neg(axis):
    return [-a for a in axis]


X, Y, Z = [1, 0, 0], [0, 1, 0], [0, 0, 1]


def mirror(v):
    return [v[0], -v[1], v[2]]


def human():
    J = []
    M = []
    S = []

    def joint(name, parent, offset, dofs):
        J.append({"name": name, "parent": parent, "offset": [round(v, 4) for v in offset], "dofs": dofs})

    def marker(name, joint_, offset, weight=1.0):
        M.append({"name": name, "joint": joint_, "offset": [round(v, 4) for v in offset], "weight": weight})

    joint("pelvis", None, [0, 0, 0.93], [
        trans("pelvis_tx", X), trans("pelvis_ty", Y), trans("pelvis_tz", Z),
        rot("pelvis_yaw", Z, -360, 360), rot("pelvis_tilt", Y, -80, 80), rot("pelvis_list", X, -60, 60)])
    joint("spine_lower", "pelvis", [-0.02, 0, 0.10], [
        rot("spine_lower_flex", Y, -30, 45), rot("spine_lower_bend", X, -30, 30)])
    joint("spine_mid", "spine_lower", [0, 0, 0.12], [
        rot("spine_mid_flex", Y, -20, 30), rot("spine_mid_bend", X, -20, 20), rot("spine_mid_twist", Z, -30, 30)])
    joint("spine_upper", "spine_mid", [0, 0, 0.14], [
        rot("spine_upper_flex", Y, -20, 30), rot("spine_upper_bend", X, -20, 20),
        rot("spine_upper_twist", Z, -30, 30)])
    joint("neck", "spine_upper", [0.01, 0, 0.16], [rot("neck_flex", Y, -40, 50), rot("neck_bend", X, -35, 35)])
    joint("head", "neck", [0, 0, 0.10], [
        rot("head_flex", Y, -30, 30), rot("head_bend", X, -20, 20), rot("head_twist", Z, -70, 70)])
    for side, s in (("l", 1), ("r", -1)):
        # axes chosen so that a positive angle is the anatomical direction on both sides
        sx = X if s > 0 else neg(X)
        sz = Z if s > 0 else neg(Z)
        sy = Y if s > 0 else neg(Y)
        joint(f"clavicle_{side}", "spine_upper", [0, s * 0.03, 0.11], [
            rot(f"clavicle_{side}_elev", sx, -35, 30), rot(f"clavicle_{side}_prot", neg(sz), -20, 25)])
        joint(f"shoulder_{side}", f"clavicle_{side}", [0, s * 0.16, 0], [
            rot(f"shoulder_{side}_abd", sx, -95, 95), rot(f"shoulder_{side}_flex", neg(sz), -60, 100),
            rot(f"shoulder_{side}_rot", sy, -80, 80)])
        joint(f"elbow_{side}", f"shoulder_{side}", [0, s * 0.29, 0], [rot(f"elbow_{side}_flex", neg(sz), 0, 145)])
        joint(f"forearm_{side}", f"elbow_{side}", [0, s * 0.12, 0], [rot(f"forearm_{side}_pron", sy, -80, 80)])
        joint(f"wrist_{side}", f"forearm_{side}", [0, s * 0.13, 0], [
            rot(f"wrist_{side}_flex", neg(sx), -70, 70), rot(f"wrist_{side}_dev", neg(sz), -25, 30)])
        joint(f"hip_{side}", "pelvis", [0, s * 0.09, 0], [
            # hip extension to 35° (published passive ranges reach 30°; sprinting toe-off 25-30°)
            rot(f"hip_{side}_flex", neg(Y), -35, 120), rot(f"hip_{side}_abd", sx, -25, 45),
            rot(f"hip_{side}_rot", sz, -40, 45)])
        joint(f"knee_{side}", f"hip_{side}", [0, 0, -0.43], [rot(f"knee_{side}_flex", Y, 0, 150)])
        joint(f"ankle_{side}", f"knee_{side}", [0, 0, -0.42], [
            # dorsiflexion to 45° (weight-bearing: deep squats and the stance of a sprint reach 35-45°)
            rot(f"ankle_{side}_dorsi", neg(Y), -50, 45), rot(f"ankle_{side}_inv", neg(sx), -20, 30)])
        joint(f"toe_{side}", f"ankle_{side}", [0.14, 0, -0.05], [rot(f"toe_{side}_flex", neg(Y), -30, 60)])
    # Order joints: spine chain first, then arms, then legs (parents always before children).
    order = ["pelvis", "spine_lower", "spine_mid", "spine_upper", "neck", "head"]
    for part in ("clavicle", "shoulder", "elbow", "forearm", "wrist"):
        order += [f"{part}_l"]
    for part in ("clavicle", "shoulder", "elbow", "forearm", "wrist"):
        order += [f"{part}_r"]
    for side in "lr":
        order += [f"hip_{side}", f"knee_{side}", f"ankle_{side}", f"toe_{side}"]
    by = {j["name"]: j for j in J}
    J = [by[n] for n in order]

    # Plug-in Gait style full-body marker set (41 markers: PiG's 39 plus the 5th metatarsal heads).
    marker("LFHD", "head", [0.09, 0.06, 0.09])
    marker("RFHD", "head", [0.09, -0.06, 0.09])
    marker("LBHD", "head", [-0.08, 0.06, 0.11])
    marker("RBHD", "head", [-0.08, -0.06, 0.11])
    marker("C7", "spine_upper", [-0.08, 0, 0.16])
    marker("T10", "spine_mid", [-0.10, 0, 0.05])
    marker("CLAV", "spine_upper", [0.08, 0, 0.12])
    marker("STRN", "spine_mid", [0.11, 0, 0.10])
    marker("RBAK", "spine_upper", [-0.10, -0.08, 0.06])
    marker("LASI", "pelvis", [0.07, 0.12, 0.08])
    marker("RASI", "pelvis", [0.07, -0.12, 0.08])
    marker("LPSI", "pelvis", [-0.10, 0.045, 0.10])
    marker("RPSI", "pelvis", [-0.10, -0.045, 0.10])
    for side, P in (("l", "L"), ("r", "R")):
        s = 1 if side == "l" else -1

        def m(v, s=s):
            return [v[0], s * v[1], v[2]]

        marker(f"{P}SHO", f"clavicle_{side}", m([0.0, 0.17, 0.04]))
        marker(f"{P}UPA", f"shoulder_{side}", m([-0.04, 0.15, 0.01]))
        marker(f"{P}ELB", f"shoulder_{side}", m([-0.02, 0.29, 0.03]))
        marker(f"{P}FRM", f"elbow_{side}", m([0.0, 0.08, -0.04]))
        marker(f"{P}WRA", f"forearm_{side}", m([0.03, 0.13, 0.0]))
        marker(f"{P}WRB", f"forearm_{side}", m([-0.03, 0.13, 0.0]))
        marker(f"{P}FIN", f"wrist_{side}", m([0.0, 0.08, -0.01]))
        marker(f"{P}THI", f"hip_{side}", m([0.0, 0.08, -0.22]))
        marker(f"{P}KNE", f"hip_{side}", m([0.0, 0.055, -0.43]))
        marker(f"{P}TIB", f"knee_{side}", m([0.0, 0.06, -0.20]))
        marker(f"{P}ANK", f"knee_{side}", m([0.0, 0.045, -0.42]))
        marker(f"{P}HEE", f"ankle_{side}", m([-0.06, 0.0, -0.04]))
        marker(f"{P}MT5", f"ankle_{side}", m([0.11, 0.045, -0.05]))
        marker(f"{P}TOE", f"toe_{side}", m([0.04, 0.0, -0.015]))
        S.append({"name": f"heel_sole_{side}", "joint": f"ankle_{side}", "offset": [-0.05, 0, -0.08]})
        S.append({"name": f"ball_sole_{side}", "joint": f"ankle_{side}", "offset": [0.13, 0, -0.08]})
        S.append({"name": f"toe_tip_{side}", "joint": f"toe_{side}", "offset": [0.05, 0, -0.03]})
        S.append({"name": f"hand_tip_{side}", "joint": f"wrist_{side}", "offset": [0, s * 0.18, 0]})
    S.append({"name": "head_top", "joint": "head", "offset": [0, 0, 0.20]})
    return {
        "name": "human",
        "description": "Capture subject: 24 segments, anatomical limits, Plug-in Gait style marker set (41). "
                       "Rest pose: T-pose, facing +X, left +Y.",
        "units": "m", "up": "Z", "forward": "X", "rest_pose": "T",
        "joints": J, "markers": M, "sites": S,
        # the ROM trial starts standing still in "relaxed"; a static trial names its own (--posture T)
        "calibration_postures": human_calibration_postures(),
        "calibration_posture": "relaxed",
    }


def human_calibration_postures():
    """What the subject holds while the calibration takes it as known (see retarget.calibration.posture).

    Only the DOFs whose zero the Plug-in Gait markers cannot fix are stated
    the rest come from the
    markers. Common to all: trunk upright, head level and looking ahead, clavicles neutral, feet and
    toes flat on the floor. The arms differ: "relaxed" (at the sides the way mocap.synth's standing
    poses and the start of its ROM hold them: forearms 20° pronated, wrists 5° flexed), "T" (out to
    the sides, palms down) and "A" (45° down, forearms 10° pronated).
    """
    common = {f"spine_{part}_{axis}": 0.0 for part, axes in
              (("lower", ("flex", "bend")), ("mid", ("flex", "bend", "twist")), ("upper", ("flex", "bend", "twist")))
              for axis in axes}
    common |= {"neck_flex": 0.0, "neck_bend": 0.0, "head_flex": 0.0, "head_bend": 0.0, "head_twist": 0.0}
    for side in "lr":
        common |= {f"clavicle_{side}_elev": 0.0, f"clavicle_{side}_prot": 0.0, f"toe_{side}_flex": 0.0}
    # the sole's forward and sideways directions (the foot frame's X and Y) are level when it is flat
    level = {f"ankle_{side}": [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]] for side in "lr"}
    trunk = "trunk upright, head level and looking ahead, feet and toes flat on the floor"
    arms = {
        "relaxed": ("arms relaxed at the sides (forearms 20° pronated, wrists 5° flexed)", 20.0, 5.0),
        "T": ("T-pose: arms out to the sides, palms down", 0.0, 0.0),
        "A": ("A-pose: arms 45° down, forearms 10° pronated", 10.0, 0.0),
    }
    out = {}
    for name, (what, pron, flex) in arms.items():
        degrees = dict(common)
        for side in "lr":
            degrees |= {f"forearm_{side}_pron": pron, f"wrist_{side}_flex": flex, f"wrist_{side}_dev": 0.0}
        out[name] = {"description": f"{what}; {trunk}", "sigma_deg": 2.0, "degrees": degrees, "level": level}
    return out


def _bone_frame(direction, up_hint):
    """Rotation whose Y axis is ``direction`` (a Mixamo-style bone frame)."""
    y = np.asarray(direction, float)
    y /= np.linalg.norm(y)
    x = np.cross(y, up_hint)
    if np.linalg.norm(x) < 1e-6:
        x = np.cross(y, [1.0, 0, 0])
    x /= np.linalg.norm(x)
    z = np.cross(x, y)
    return np.stack([x, y, z], axis=1)


def _framed_rig(name, world_positions, parents, dof_maker, root_dofs, description, units, up,
                forward, rest_pose, up_hint, markers=(), sites=()):
    """Joints whose local Y axis points at their (first) child, from world rest positions."""
    names = list(world_positions)
    children = {n: [c for c in names if parents[c] == n] for n in names}
    A = {}
    for n in names:
        kids = children[n]
        if parents[n] is None or not kids:
            A[n] = np.eye(3) if parents[n] is None else A[parents[n]]
            continue
        d = np.asarray(world_positions[kids[0]], float) - np.asarray(world_positions[n], float)
        A[n] = _bone_frame(d, up_hint)
    joints = []
    for n in names:
        p = parents[n]
        if p is None:
            offset = list(world_positions[n])
            R = np.eye(3)
        else:
            offset = list(A[p].T @ (np.asarray(world_positions[n], float) - np.asarray(world_positions[p], float)))
            R = A[p].T @ A[n]
        j = {"name": n, "parent": p, "offset": [round(float(v), 4) for v in offset],
             "dofs": root_dofs if p is None else dof_maker(n)}
        if not np.allclose(R, np.eye(3)):
            j["rest_rotation"] = [[round(float(v), 9) for v in row] for row in R]
        joints.append(j)
    return {"name": name, "description": description, "units": units, "up": up, "forward": forward,
            "rest_pose": rest_pose, "joints": joints, "markers": list(markers), "sites": list(sites)}


def game():
    # Mixamo-like character: Y up, centimetres, facing +Z, left +X, A-pose, longer legs, shorter torso.
    P = {}
    par = {}

    def j(name, parent, pos):
        P[name] = [float(v) for v in pos]
        par[name] = parent

    c = np.cos(np.radians(45))
    s = np.sin(np.radians(45))
    j("Hips", None, [0, 102, 0])
    j("Spine", "Hips", [0, 112, -1])
    j("Spine1", "Spine", [0, 124, -1])
    j("Spine2", "Spine1", [0, 137, -1])
    j("Neck", "Spine2", [0, 153, 0])
    j("Head", "Neck", [0, 162, 1])
    j("HeadTop_End", "Head", [0, 184, 2])
    for side, sx in (("Left", 1), ("Right", -1)):
        j(f"{side}Shoulder", "Spine2", [sx * 4, 148, 0])
        sh = np.array([sx * 18.0, 147.0, 0.0])
        j(f"{side}Arm", f"{side}Shoulder", sh)
        el = sh + 28 * np.array([sx * c, -s, 0])
        j(f"{side}ForeArm", f"{side}Arm", el)
        wr = el + 26 * np.array([sx * c, -s, 0])
        j(f"{side}Hand", f"{side}ForeArm", wr)
        j(f"{side}HandMiddle_End", f"{side}Hand", wr + 18 * np.array([sx * c, -s, 0]))
        j(f"{side}UpLeg", "Hips", [sx * 10, 97, 0])
        j(f"{side}Leg", f"{side}UpLeg", [sx * 10, 52, 0.5])
        j(f"{side}Foot", f"{side}Leg", [sx * 10, 8.5, -1])
        j(f"{side}ToeBase", f"{side}Foot", [sx * 10, 2.5, 13])
        j(f"{side}Toe_End", f"{side}ToeBase", [sx * 10, 2.5, 21])

    def dofs(name):
        if name.endswith("_End"):
            return []
        # Hinge-like X limits in this rig's bone frames (a positive X turn swings the limb forward):
        # knees bend backward (negative), hips and elbows flex forward (positive).
        lim = {"Leg": (-160, 5), "UpLeg": (-45, 130), "ForeArm": (-5, 160)}
        part = name.removeprefix("Left").removeprefix("Right")
        out = []
        for ax in "ZXY":
            lo, hi = -180, 180
            if ax == "X" and part in lim:
                lo, hi = lim[part]
            out.append(rot(f"{name}_{ax}rotation", {"X": X, "Y": Y, "Z": Z}[ax], lo, hi))
        return out

    root = [trans("Hips_Xposition", X), trans("Hips_Yposition", Y), trans("Hips_Zposition", Z),
            rot("Hips_Zrotation", Z, -360, 360), rot("Hips_Xrotation", X, -180, 180),
            rot("Hips_Yrotation", Y, -360, 360)]
    sites = [{"name": f"{s}_toe_tip", "joint": f"{s}Toe_End", "offset": [0, 0, 0]} for s in ("Left", "Right")]
    return _framed_rig("game", P, par, dofs, root,
                       "Game character (Mixamo-like names): Y up, centimetres, facing +Z, A-pose rest, "
                       "bone frames with Y along each bone; longer legs and shorter torso than 'human'.",
                       "cm", "Y", "Z", "A", np.array([0.0, 0.0, 1.0]), sites=sites)


def humanoid_robot():
    # Small humanoid robot: Z up, metres, facing +X, arms hanging down at rest, no clavicles.
    J = []

    def joint(name, parent, offset, dofs):
        J.append({"name": name, "parent": parent, "offset": offset, "dofs": dofs})

    joint("base_link", None, [0, 0, 0.62], [
        trans("base_x", X), trans("base_y", Y), trans("base_z", Z),
        rot("base_yaw", Z, -360, 360), rot("base_pitch", Y, -45, 45), rot("base_roll", X, -30, 30)])
    joint("torso", "base_link", [0, 0, 0.12], [rot("torso_yaw", Z, -45, 45)])
    joint("head", "torso", [0, 0, 0.32], [rot("head_pan", Z, -80, 80), rot("head_tilt", Y, -30, 40)])
    for side, s in (("l", 1), ("r", -1)):
        sx = X if s > 0 else neg(X)
        sz = Z if s > 0 else neg(Z)
        joint(f"{side}_shoulder", "torso", [0, s * 0.16, 0.26], [
            rot(f"{side}_shoulder_pitch", neg(Y), -90, 150), rot(f"{side}_shoulder_roll", sx, -10, 100),
            rot(f"{side}_shoulder_yaw", sz, -90, 90)])
        joint(f"{side}_elbow", f"{side}_shoulder", [0, 0, -0.20], [rot(f"{side}_elbow_pitch", neg(Y), 0, 130)])
        joint(f"{side}_hand", f"{side}_elbow", [0, 0, -0.18], [])
        joint(f"{side}_hip", "base_link", [0, s * 0.07, -0.05], [
            rot(f"{side}_hip_yaw", sz, -30, 30), rot(f"{side}_hip_roll", sx, -20, 35),
            rot(f"{side}_hip_pitch", neg(Y), -30, 110)])
        joint(f"{side}_knee", f"{side}_hip", [0, 0, -0.26], [rot(f"{side}_knee_pitch", Y, 0, 135)])
        joint(f"{side}_ankle", f"{side}_knee", [0, 0, -0.25], [
            rot(f"{side}_ankle_pitch", neg(Y), -40, 30), rot(f"{side}_ankle_roll", neg(sx), -20, 20)])
        joint(f"{side}_foot", f"{side}_ankle", [0.08, 0, -0.06], [])
    sites = []
    for side in "lr":
        sites += [{"name": f"{side}_heel_sole", "joint": f"{side}_ankle", "offset": [-0.04, 0, -0.06]},
                  {"name": f"{side}_toe_sole", "joint": f"{side}_ankle", "offset": [0.11, 0, -0.06]}]
    order = ["base_link", "torso", "head"]
    for side in "lr":
        order += [f"{side}_shoulder", f"{side}_elbow", f"{side}_hand"]
    for side in "lr":
        order += [f"{side}_hip", f"{side}_knee", f"{side}_ankle", f"{side}_foot"]
    by = {j["name"]: j for j in J}
    return {"name": "humanoid_robot",
            "description": "Small humanoid robot: no clavicles or spine, 1-DOF elbows and knees, tight "
                           "limits, arms hanging at rest (I-pose). Z up, metres, facing +X.",
            "units": "m", "up": "Z", "forward": "X", "rest_pose": "I",
            "joints": [by[n] for n in order], "markers": [], "sites": sites}


def robot_arm():
    J = [
        {"name": "base", "parent": None, "offset": [0, 0, 0], "dofs": []},
        {"name": "turret", "parent": "base", "offset": [0, 0, 0.10], "dofs": [rot("base_yaw", Z, -170, 170)]},
        {"name": "upper_arm", "parent": "turret", "offset": [0, 0, 0.25],
         "dofs": [rot("shoulder_pitch", Y, -100, 100)]},
        {"name": "forearm", "parent": "upper_arm", "offset": [0, 0, 0.40], "dofs": [rot("elbow_pitch", Y, -150, 150)]},
        {"name": "wrist", "parent": "forearm", "offset": [0, 0, 0.35], "dofs": [
            rot("wrist_pitch", Y, -120, 120), rot("wrist_roll", Z, -180, 180)]},
        {"name": "tool", "parent": "wrist", "offset": [0, 0, 0.10], "dofs": []},
    ]
    return {"name": "robot_arm",
            "description": "The seed's robot arm: a 5-DOF serial chain on a fixed base (yaw, three pitches, "
                           "roll); the 'tool' site is the end effector. Z up, metres.",
            "units": "m", "up": "Z", "forward": "X", "rest_pose": "upright",
            "joints": J, "markers": [], "sites": [{"name": "end_effector", "joint": "tool", "offset": [0, 0, 0]}]}


def car():
    J = [{"name": "chassis", "parent": None, "offset": [0, 0, 0.35], "dofs": [
        trans("chassis_x", X), trans("chassis_y", Y), trans("chassis_z", Z), rot("chassis_yaw", Z, -720, 720)]}]
    for name, x, y in (("wheel_fl", 1.3, 0.8), ("wheel_fr", 1.3, -0.8),
                       ("wheel_rl", -1.3, 0.8), ("wheel_rr", -1.3, -0.8)):
        J.append({"name": name, "parent": "chassis", "offset": [x, y, -0.0],
                  "dofs": [rot(f"{name}_spin", Y, None, None)]})
    return {"name": "car",
            "description": "The seed's car: a chassis and four identical wheels spinning about their axles. "
                           "Z up, metres, driving along +X. Wheel radius 0.35 m.",
            "units": "m", "up": "Z", "forward": "X", "rest_pose": "-",
            "joints": J, "markers": [], "sites": [], "meta": {"wheel_radius": 0.35, "wheel_width": 0.25}}


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    for rig in (human(), game(), humanoid_robot(), robot_arm(), car()):
        path = OUT / f"{rig['name']}.json"
        path.write_text(json.dumps(rig, indent=1) + "\n")
        print("wrote", path)


if __name__ == "__main__":
    main()
