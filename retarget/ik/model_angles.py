"""The fitted leg angles in Plug-in Gait's conventions, compared with the angles a C3D file stores.

Plug-in Gait and CGM write their joint angles into the C3D as POINTs (``LHipAngles`` …: three
angles in degrees, flexion / adduction / internal rotation for the hip, flexion first for knee and
ankle). A fit of the same capture gives its own angles; putting them side by side tells a user how
far the two models' conventions and joint definitions differ (a constant offset: another zero, e.g. a
different knee axis or foot definition) and whether they move alike (the correlation).

Only what the two models share is compared: the hip's three rotations, the knee's and the ankle's
flexion (the ``human`` rig's knee has one DOF and its ankle no axial rotation, so PiG's other knee and
ankle components are left out, not guessed). Signs are not assumed from DOF names: each DOF is moved
a little from the rest pose and its effect read off the skeleton's own geometry (flexion moves the
knee forward, adduction moves it towards the midline, internal rotation turns the toes inwards,
knee flexion moves the ankle back, dorsiflexion lifts the toes), so a rig whose axes point the other
way still compares right.
"""

from __future__ import annotations

import numpy as np

from mocap.kinematics import joint_positions
from mocap.model_outputs import ModelOutputs, compare_angles
from mocap.skeleton import Skeleton

__all__ = ["COMPARED", "model_angle_comparison", "pig_leg_angles"]

#: PiG output (without side) -> the human rig's DOF suffix per component (None: not compared).
COMPARED: dict[str, tuple[str | None, str | None, str | None]] = {
    "HipAngles": ("hip_{s}_flex", "hip_{s}_abd", "hip_{s}_rot"),
    "KneeAngles": ("knee_{s}_flex", None, None),
    "AnkleAngles": ("ankle_{s}_dorsi", None, None),
}
COMPONENTS = {"HipAngles": ("flexion", "adduction", "internal rotation"),
              "KneeAngles": ("flexion", "varus", "internal rotation"),
              "AnkleAngles": ("dorsiflexion", "inversion", "rotation")}
_JOINTS = ("hip_{s}", "knee_{s}", "ankle_{s}", "toe_{s}")


def _unit(v: np.ndarray) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v / n if n > 0 else v


def _signs(skeleton: Skeleton, side: str) -> dict[str, float]:
    """+1 or -1 per DOF name of one leg: the sign that makes the DOF read as PiG's angle."""
    hip, knee, ankle, toe = (skeleton.joint_index(j.format(s=side)) for j in _JOINTS)
    other = skeleton.joint_index(_JOINTS[0].format(s="r" if side == "l" else "l"))
    q0 = np.asarray(skeleton.clip_to_limits(np.zeros(skeleton.n_dofs)), dtype=float).reshape(-1)
    P0 = joint_positions(skeleton, q0)
    up = np.array([0.0, 0.0, 1.0])
    forward = _unit((P0[toe] - P0[ankle]) * [1, 1, 0])
    medial = _unit((P0[other] - P0[hip]) * [1, 1, 0])
    probes = {"flex": (knee, forward), "abd": (knee, medial), "rot": (toe, medial)}
    out = {}
    for dof in (f"hip_{side}_flex", f"hip_{side}_abd", f"hip_{side}_rot", f"knee_{side}_flex", f"ankle_{side}_dorsi"):
        q = q0.copy()
        q[skeleton.dof_index(dof)] += 0.1
        moved = joint_positions(skeleton, q) - P0
        if dof.startswith("hip"):
            joint, direction = probes[dof.rsplit("_", 1)[1]]
            effect = float(moved[joint] @ direction)
        elif dof.startswith("knee"):
            effect = -float(moved[ankle] @ forward)  # flexion takes the ankle back
        else:
            effect = float(moved[toe] @ up)  # dorsiflexion lifts the toes
        out[dof] = 1.0 if effect > 0 else -1.0
    return out


def pig_leg_angles(skeleton: Skeleton, q: np.ndarray) -> dict[str, np.ndarray]:
    """``{"LHipAngles": (F, 3) degrees, …}`` in PiG's conventions, NaN for components not compared.

    ``q`` : ndarray (F, D) radians/metres, the skeleton's DOFs. Empty when the skeleton lacks the
    ``human`` rig's leg joints and DOFs.
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    names = set(skeleton.dof_names)
    out: dict[str, np.ndarray] = {}
    for side, prefix in (("l", "L"), ("r", "R")):
        wanted = {d.format(s=side) for dofs in COMPARED.values() for d in dofs if d}
        if not wanted <= names or not all(j.format(s=side) in skeleton.joint_names for j in _JOINTS):
            continue
        signs = _signs(skeleton, side)
        for output, dofs in COMPARED.items():
            a = np.full((q.shape[0], 3), np.nan)
            for c, dof in enumerate(dofs):
                if dof is not None:
                    name = dof.format(s=side)
                    a[:, c] = signs[name] * np.degrees(q[:, skeleton.dof_index(name)])
            out[prefix + output] = a
    return out


def model_angle_comparison(outputs: ModelOutputs | None, skeleton: Skeleton, q: np.ndarray,
                           frames: np.ndarray | None = None) -> dict | None:
    """The fit report's ``model_output_angles``: per PiG angle the file stores and the fit can give,
    per compared component: frames, mean difference (ours − file's), RMS, largest |difference| and
    correlation, in degrees. ``None`` when the file stores no such angle or the rig has no such DOFs.

    ``frames`` : ndarray (F,) bool, the frames to compare (the fit's good frames: a failed frame's pose
    says nothing of the subject); a stored angle of exactly (0, 0, 0) is an exporter's "absent", as
    exact-zero marker samples are, and is left out too.
    """
    if outputs is None or "angle" not in outputs.kinds:
        return None
    angles = outputs.of_kind("angle")
    values = np.where((angles.values == 0.0).all(axis=-1, keepdims=True), np.nan, angles.values)
    stored = ModelOutputs(angles.names, angles.kinds, values, angles.units)
    ours = pig_leg_angles(skeleton, q)
    if frames is not None:
        for a in ours.values():
            a[~np.asarray(frames, dtype=bool)] = np.nan
    rows = []
    for r in compare_angles(stored, ours):
        kind = next(k for k in COMPARED if r.name.endswith(k))
        for c, label in enumerate(COMPONENTS[kind]):
            if not np.isfinite(r.rms_deg[c]):
                continue
            rows.append({"output": r.name, "component": label, "frames": r.frames,
                         "mean_diff_deg": round(float(r.mean_diff_deg[c]), 3), "rms_deg": round(float(r.rms_deg[c]), 3),
                         "max_abs_deg": round(float(r.max_abs_deg[c]), 3),
                         "correlation": None if not np.isfinite(r.correlation[c]) else round(float(r.correlation[c]), 4)})
    return {"convention": "Plug-in Gait (ours − the file's; degrees)", "compared": rows} if rows else None
