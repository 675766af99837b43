"""Joint correspondence between two skeletons: by name, by topology, and from a user's TOML file.

Each skeleton's joints get **semantic labels** — the pivots that every humanoid has, named after the
joint, not the bone: ``pelvis``, ``chest``, ``neck``, ``head`` and, per side, ``clavicle``,
``shoulder``, ``elbow``, ``wrist``, ``hip``, ``knee``, ``ankle``, ``toe`` (``hip_l``, ``knee_r`` …).
Two joints with the same label correspond. Labels come from

* **names**, after removing namespaces (``mixamorig:``), rig prefixes (``Bip01``) and the side, which
  may be spelled ``Left``/``Right``, ``L``/``R`` (``LHipJoint``), ``l_``/``r_``, ``_l``/``_r``,
  ``.L``/``.R`` or a glued ``l``/``r`` (``lhand``). The remaining base name is looked up in a table
  covering Mixamo (``LeftUpLeg``, ``LeftForeArm``), CMU/BVH (``LeftHip``, ``LeftCollar``, ``lowerneck``),
  Plug-in Gait style names, our human rig (``hip_l``, ``knee_l``) and the humanoid robot (``l_knee``).
  Ambiguous words are settled by what else the skeleton has on that side: ``Shoulder`` is the
  clavicle when an ``Arm`` follows it and no ``Collar`` exists, otherwise the shoulder pivot;
  ``ForeArm`` is the elbow unless there is an ``Elbow`` (then it is a twist joint); ``Hand`` is the
  wrist unless there is a ``Wrist``; ``Foot`` is the ankle unless there is an ``Ankle`` (then it is the
  toe/ball, like the robot's ``l_foot``).
* **topology**: ``pelvis`` is the lowest common ancestor of the two hips, ``chest`` that of the two
  shoulders (or clavicles); a missing ``knee``/``elbow`` between a known hip and ankle (shoulder and
  wrist) is the joint nearest the middle of that chain; a missing ``toe`` is the ankle's only child.

Joints between two mapped joints (spine segments, twist joints, ``LHipJoint``) are *chain* joints:
:mod:`retarget.motion_transfer` shares the chain's rotation among them. Everything else unmapped keeps its
rest pose.

A **mapping file** (TOML) overrides or completes the automatic result::

    auto = true                      # start from the automatic mapping (default)
    [joints]                         # source joint = target joint ("" unmaps the source joint)
    "LeftUpLeg" = "thigh.L"
    [source_labels]                  # teach the name matcher: joint = label
    "Bone.003" = "knee_l"
    [target_labels]
    "MyPelvis" = "pelvis"
    exclude = ["LHipJoint"]          # (top level) joints of either skeleton never mapped
"""

from __future__ import annotations

import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mocap.errors import FormatError, SpecificationError
from mocap.kinematics import rest_pose
from mocap.skeleton import Skeleton

__all__ = [
    "LABELS",
    "SIDED_LABELS",
    "JointMapping",
    "auto_mapping",
    "label_joints",
    "load_mapping_file",
    "lowest_common_ancestor",
    "mapping_from_dict",
    "resolve_mapping",
    "split_side",
]

#: Labels of joints on the body's midline, root to head.
CENTRAL_LABELS = ("pelvis", "chest", "neck", "head")
#: Labels that exist once per side (suffix ``_l`` / ``_r``), proximal to distal.
SIDED_LABELS = ("clavicle", "shoulder", "elbow", "wrist", "hip", "knee", "ankle", "toe")
LABELS = CENTRAL_LABELS + tuple(f"{b}_{s}" for b in SIDED_LABELS for s in "lr")

#: Base name (lower case, no separators, no side, trailing digits removed) -> label base.
_BASES = {
    "clavicle": "clavicle", "collar": "clavicle", "collarbone": "clavicle", "scapula": "clavicle",
    "clav": "clavicle",
    "upperarm": "shoulder", "uparm": "shoulder", "arm": "shoulder", "humerus": "shoulder",
    "shoulder": "?shoulder",
    "forearm": "?forearm", "lowerarm": "elbow", "loarm": "elbow", "elbow": "elbow",
    "hand": "?hand", "wrist": "wrist",
    "upleg": "hip", "thigh": "hip", "upperleg": "hip", "femur": "hip", "hip": "hip",
    "leg": "knee", "knee": "knee", "shin": "knee", "calf": "knee", "lowerleg": "knee", "loleg": "knee",
    "tibia": "knee",
    "foot": "?foot", "ankle": "ankle",
    "toe": "toe", "toebase": "toe", "toes": "toe", "ball": "toe",
    "neck": "neck", "lowerneck": "neck", "cervical": "neck",
    "head": "head", "skull": "head",
}
_UPPER_ARM_WORDS = {"upperarm", "uparm", "arm", "humerus"}
_PREFIX_TOKENS = {"bip", "biped", "def", "mixamorig", "character", "armature", "sk", "rig", "org"}
_CAMEL = re.compile(r"[A-Z]+(?![a-z])|[A-Z]?[a-z]+|\d+")


def _tokens(name: str) -> list[str]:
    tail = name.split(":")[-1].split("|")[-1]
    out: list[str] = []
    for chunk in re.split(r"[\s_\-.]+", tail):
        out.extend(_CAMEL.findall(chunk))
    while out and (out[0].lower().rstrip("0123456789") in _PREFIX_TOKENS or out[0].isdigit()):
        out.pop(0)
    return out


def _strip_digits(base: str) -> str:
    return base.rstrip("0123456789") or base


def split_side(name: str) -> tuple[str | None, str]:
    """``(side, base)`` of a joint name: side ``"l"``, ``"r"`` or None; base lower case, no digits.

    >>> split_side("mixamorig:LeftUpLeg"), split_side("LHipJoint"), split_side("hip_l")
    (('l', 'upleg'), ('l', 'hipjoint'), ('l', 'hip'))
    >>> split_side("lowerback"), split_side("rhand"), split_side("Neck1")
    ((None, 'lowerback'), ('r', 'hand'), (None, 'neck'))
    """
    toks = [t.lower() for t in _tokens(name)]
    side = None
    words = {"left": "l", "l": "l", "right": "r", "r": "r"}
    if len(toks) > 1 and toks[0] in words:
        side, toks = words[toks[0]], toks[1:]
    elif len(toks) > 1 and toks[-1] in words:
        side, toks = words[toks[-1]], toks[:-1]
    elif toks:
        for word, s in (("left", "l"), ("right", "r")):
            if toks[0].startswith(word) and len(toks[0]) > len(word):
                side, toks = s, [toks[0][len(word):]] + toks[1:]
                break
        else:
            first = toks[0]
            if first[:1] in "lr" and _strip_digits("".join([first[1:]] + toks[1:])) in _BASES:
                side, toks = first[0], [first[1:]] + toks[1:]
    return side, _strip_digits("".join(toks))


def lowest_common_ancestor(skeleton: Skeleton, a: int, b: int) -> int:
    """The deepest joint that is an ancestor of (or equal to) both ``a`` and ``b``."""
    common = np.flatnonzero(skeleton.ancestors[a] & skeleton.ancestors[b])
    if common.size == 0:
        raise SpecificationError(f"joints {skeleton.joint_names[a]!r} and {skeleton.joint_names[b]!r} "
                                 "are in different trees")
    return int(common[-1])  # topological order: the last common ancestor is the deepest


def _depth(skeleton: Skeleton, j: int) -> int:
    return int(skeleton.ancestors[j].sum())


def label_joints(skeleton: Skeleton, *, extra: Mapping[str, str] | None = None,
                 exclude: frozenset[str] = frozenset()) -> dict[str, str]:
    """Semantic labels of ``skeleton``'s joints: ``{label: joint name}`` (see the module docstring).

    ``extra`` maps joint names to labels and wins over the name rules; ``exclude`` lists joints that
    get no label.
    """
    extra = dict(extra or {})
    for joint, label in extra.items():
        skeleton.joint_index(joint)
        if label not in LABELS:
            raise SpecificationError(f"unknown label {label!r} for joint {joint!r}; labels: {', '.join(LABELS)}")
    names = skeleton.joint_names
    parsed = {j: split_side(n) for j, n in enumerate(names) if n not in exclude and n not in extra}
    by_side: dict[tuple[str | None, str], list[int]] = {}
    for j, key in parsed.items():
        by_side.setdefault(key, []).append(j)

    def has(side: str | None, *bases: str) -> list[int]:
        return [j for b in bases for j in by_side.get((side, b), [])]

    candidates: dict[str, list[int]] = {}
    for j, (side, base) in parsed.items():
        kind = _BASES.get(base)
        if kind is None:
            continue
        if kind.startswith("?"):
            kind = kind[1:]
            if kind == "shoulder":
                arm_after = any(skeleton.ancestors[k, j] and k != j for k in has(side, *_UPPER_ARM_WORDS))
                kind = "clavicle" if arm_after and not has(side, "clavicle", "collar", "collarbone") else "shoulder"
            elif kind == "forearm":
                kind = "" if has(side, "elbow") else "elbow"
            elif kind == "hand":
                kind = "" if has(side, "wrist") else "wrist"
            elif kind == "foot":
                ankles = has(side, "ankle")
                if not ankles:
                    kind = "ankle"
                elif any(skeleton.ancestors[j, a] for a in ankles) and not has(side, "toe", "toebase", "toes"):
                    kind = "toe"
                else:
                    kind = ""
        if not kind:
            continue
        if kind in SIDED_LABELS:
            if side is None:
                continue
            kind = f"{kind}_{side}"
        elif side is not None:
            continue
        candidates.setdefault(kind, []).append(j)
    labels = {lab: names[min(js, key=lambda k: (_depth(skeleton, k), k))] for lab, js in candidates.items()}
    for joint, label in extra.items():
        labels = {lab: jn for lab, jn in labels.items() if jn != joint}
        labels[label] = joint
    _complete_by_topology(skeleton, labels, set(extra.values()), exclude)
    return labels


def _complete_by_topology(skeleton: Skeleton, labels: dict[str, str], fixed: set[str],
                          exclude: frozenset[str]) -> None:
    idx = skeleton.joint_index
    for lab, (a, b) in {"pelvis": ("hip_l", "hip_r"), "chest": ("clavicle_l", "clavicle_r")}.items():
        if lab in fixed:
            continue
        if lab == "chest" and not ("clavicle_l" in labels and "clavicle_r" in labels):
            a, b = "shoulder_l", "shoulder_r"
        if a in labels and b in labels:
            j = lowest_common_ancestor(skeleton, idx(labels[a]), idx(labels[b]))
            if skeleton.joint_names[j] not in exclude and skeleton.joint_names[j] not in (labels[a], labels[b]):
                labels[lab] = skeleton.joint_names[j]
    if "chest" in labels and labels.get("chest") == labels.get("pelvis"):
        del labels["chest"]
    positions = rest_pose(skeleton)[0]
    for side in "lr":
        for mid, (a, b) in (("knee", ("hip", "ankle")), ("elbow", ("shoulder", "wrist"))):
            key, ka, kb = f"{mid}_{side}", f"{a}_{side}", f"{b}_{side}"
            if key in labels or ka not in labels or kb not in labels:
                continue
            chain = (skeleton.chain(labels[kb], start=labels[ka])
                     if skeleton.ancestors[idx(labels[kb]), idx(labels[ka])] else [])
            inner = [j for j in chain[1:-1] if skeleton.joint_names[j] not in exclude]
            if inner:
                seg = np.linalg.norm(np.diff(positions[chain], axis=0), axis=1)
                along = np.concatenate([[0.0], np.cumsum(seg)]) / max(seg.sum(), 1e-12)
                pick = min(inner, key=lambda j: abs(along[chain.index(j)] - 0.5))
                labels[key] = skeleton.joint_names[pick]
        key = f"toe_{side}"
        if key not in labels and f"ankle_{side}" in labels:
            kids = [c for c in skeleton.children(idx(labels[f"ankle_{side}"]))
                    if skeleton.joint_names[c] not in exclude]
            if len(kids) == 1 and skeleton.bone_lengths()[kids[0]] > 0:
                labels[key] = skeleton.joint_names[kids[0]]


@dataclass(frozen=True, eq=False)
class JointMapping:
    """Corresponding joints of a source and a target skeleton.

    Attributes
    ----------
    pairs : tuple of (source joint, target joint)
        One-to-one, in the target's topological order.
    source_labels, target_labels : dict label -> joint name
        What the matcher recognised in each skeleton (for reports and error messages).
    origin : dict target joint -> ``"auto"`` or ``"file"``
    """

    source: Skeleton
    target: Skeleton
    pairs: tuple[tuple[str, str], ...]
    source_labels: dict = field(default_factory=dict)
    target_labels: dict = field(default_factory=dict)
    origin: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        seen_s: set[str] = set()
        seen_t: set[str] = set()
        for s, t in self.pairs:
            self.source.joint_index(s)
            self.target.joint_index(t)
            if s in seen_s or t in seen_t:
                raise SpecificationError(f"joint mapping is not one-to-one at {s!r} -> {t!r}")
            seen_s.add(s)
            seen_t.add(t)
        order = sorted(self.pairs, key=lambda p: self.target.joint_index(p[1]))
        object.__setattr__(self, "pairs", tuple(order))

    def as_dict(self) -> dict[str, str]:
        """``{source joint: target joint}``."""
        return dict(self.pairs)

    def target_to_source(self) -> dict[str, str]:
        return {t: s for s, t in self.pairs}

    def index_pairs(self) -> np.ndarray:
        """``(N, 2)`` int array of (source index, target index)."""
        return np.array([(self.source.joint_index(s), self.target.joint_index(t)) for s, t in self.pairs],
                        dtype=int).reshape(-1, 2)

    def label_of_target(self, joint: str) -> str | None:
        for lab, j in self.target_labels.items():
            if j == joint:
                return lab
        return None


def auto_mapping(source: Skeleton, target: Skeleton, *, source_labels: Mapping[str, str] | None = None,
                 target_labels: Mapping[str, str] | None = None,
                 exclude: frozenset[str] = frozenset()) -> JointMapping:
    """Pairs of joints with the same label; identical skeletons map every joint to itself.

    ``source_labels``/``target_labels`` (joint -> label) teach the matcher joints it cannot name.
    """
    ls = label_joints(source, extra=source_labels, exclude=exclude)
    lt = label_joints(target, extra=target_labels, exclude=exclude)
    if source.joint_names == target.joint_names and not source_labels and not target_labels:
        pairs = tuple((n, n) for n in source.joint_names if n not in exclude)
    else:
        pairs = tuple((ls[lab], lt[lab]) for lab in LABELS if lab in ls and lab in lt)
    return JointMapping(source, target, pairs, ls, lt, {t: "auto" for _, t in pairs})


@dataclass(frozen=True)
class MappingSpec:
    """The content of a mapping file (see the module docstring); applied by :func:`resolve_mapping`."""

    joints: dict = field(default_factory=dict)
    source_labels: dict = field(default_factory=dict)
    target_labels: dict = field(default_factory=dict)
    exclude: frozenset = frozenset()
    auto: bool = True
    source: str = "<dict>"


def mapping_from_dict(data: Mapping, *, source: str = "<dict>") -> MappingSpec:
    """Validate the structure of a parsed mapping file."""
    known = {"auto", "joints", "source_labels", "target_labels", "exclude", "description"}
    unknown = set(data) - known
    if unknown:
        raise FormatError(source, None, f"unknown keys {sorted(unknown)}; allowed: {sorted(known)}")
    for key in ("joints", "source_labels", "target_labels"):
        table = data.get(key, {})
        if not isinstance(table, Mapping) or not all(isinstance(k, str) and isinstance(v, str)
                                                     for k, v in table.items()):
            raise FormatError(source, f"[{key}]", "must be a table of \"joint\" = \"name\" strings")
        for v in table.values() if key != "joints" else ():
            if v not in LABELS:
                raise FormatError(source, f"[{key}]", f"unknown label {v!r}; labels: {', '.join(LABELS)}")
    exclude = data.get("exclude", [])
    if not isinstance(exclude, list) or not all(isinstance(x, str) for x in exclude):
        raise FormatError(source, "exclude", "must be a list of joint names")
    auto = data.get("auto", True)
    if not isinstance(auto, bool):
        raise FormatError(source, "auto", f"must be true or false, got {auto!r}")
    return MappingSpec(dict(data.get("joints", {})), dict(data.get("source_labels", {})),
                       dict(data.get("target_labels", {})), frozenset(exclude), auto, source)


def load_mapping_file(path: str | Path) -> MappingSpec:
    """Read a TOML mapping file (raises :class:`FormatError` naming the file and the problem)."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise FormatError(path, None, f"cannot read mapping file: {exc.strerror or exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise FormatError(path, None, f"invalid TOML: {exc}") from None
    return mapping_from_dict(data, source=path.name)


def resolve_mapping(source: Skeleton, target: Skeleton, spec: MappingSpec | None = None) -> JointMapping:
    """The automatic mapping, overridden and completed by ``spec`` (a mapping file)."""
    spec = spec or MappingSpec()
    where = spec.source
    for j in spec.source_labels:
        if j not in source.joint_names:
            raise FormatError(where, "[source_labels]", f"source skeleton {source.name!r} has no joint {j!r}")
    for j in spec.target_labels:
        if j not in target.joint_names:
            raise FormatError(where, "[target_labels]", f"target skeleton {target.name!r} has no joint {j!r}")
    base = auto_mapping(source, target, source_labels=spec.source_labels, target_labels=spec.target_labels,
                        exclude=spec.exclude)
    pairs = dict(base.pairs) if spec.auto else {}
    origin = dict(base.origin) if spec.auto else {}
    for s, t in spec.joints.items():
        if s not in source.joint_names:
            raise FormatError(where, "[joints]", f"source skeleton {source.name!r} has no joint {s!r}; "
                                                  f"joints: {', '.join(source.joint_names)}")
        if t and t not in target.joint_names:
            raise FormatError(where, "[joints]", f"target skeleton {target.name!r} has no joint {t!r}; "
                                                  f"joints: {', '.join(target.joint_names)}")
        for s_old, t_old in list(pairs.items()):
            if s_old == s or (t and t_old == t):
                del pairs[s_old]
                origin.pop(t_old, None)
        if t:
            pairs[s] = t
            origin[t] = "file"
    return JointMapping(source, target, tuple(pairs.items()), base.source_labels, base.target_labels, origin)
