"""One way to compare marker labels across files, labs and marker sets.

Capture software writes the same marker many ways: ``A22:RKNE`` (Vicon subject prefix),
``Matt:LASI``, ``rkne``, ``R.Knee`` vs ``R_Knee`` vs ``R Knee``. :func:`normalise_label` maps them
to one key (prefix dropped, upper case, separators removed); :func:`match_labels` pairs a capture's
labels with a marker set's names and says, for each pair, which rule matched:

``exact``      identical strings
``prefix``     identical after dropping a subject prefix (``A22:RKNE`` → ``RKNE``)
``case``       identical ignoring case (after the prefix)
``separator``  identical ignoring ``. _ - `` and spaces as well (``R.Knee`` → ``RKNEE``)

Only one-to-one matches are made: a key that two capture labels (or two marker-set names) share
is ambiguous and reported, not guessed. Every command that pairs labels should call
:func:`match_labels` (``fit`` stripped prefixes while ``calibrate`` did not).
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

__all__ = ["RULES", "LabelMatch", "match_labels", "normalise_label", "strip_prefix"]

RULES = ("exact", "prefix", "case", "separator")
_SEPARATORS = re.compile(r"[\s._\-]+")


def strip_prefix(label: str) -> str:
    """The label without a subject prefix: the text after the last ``:`` (``"A22:RKNE"`` → ``"RKNE"``).

    A label that is only a prefix (``"A22:"``) is returned stripped of surrounding space, unchanged.
    """
    s = str(label).strip()
    _, sep, tail = s.rpartition(":")
    return tail.strip() if sep and tail.strip() else s


def normalise_label(label: str) -> str:
    """The comparison key: prefix dropped, upper case, separators (``. _ -`` and spaces) removed."""
    return _SEPARATORS.sub("", strip_prefix(label)).upper()


def _key(label: str, rule: str) -> str:
    if rule == "exact":
        return str(label)
    s = strip_prefix(label)
    if rule == "prefix":
        return s
    if rule == "case":
        return s.upper()
    return _SEPARATORS.sub("", s).upper()


class LabelMatch(NamedTuple):
    """The result of :func:`match_labels`.

    ``pairs``: marker-set name -> capture label; ``rules``: marker-set name -> the rule that matched
    (one of :data:`RULES`); ``unmatched_set`` / ``unmatched_capture``: names left over, in order;
    ``ambiguous``: key -> the labels that share it (on either side), never matched.
    """

    pairs: dict[str, str]
    rules: dict[str, str]
    unmatched_set: tuple[str, ...]
    unmatched_capture: tuple[str, ...]
    ambiguous: dict[str, tuple[str, ...]]

    def indices(self, capture: Sequence[str], marker_set: Sequence[str]) -> np.ndarray:
        """(len(marker_set),) int: the capture column of each marker-set name, −1 where unmatched."""
        col = {str(c): i for i, c in enumerate(capture)}
        return np.array([col[self.pairs[str(n)]] if str(n) in self.pairs else -1 for n in marker_set],
                        dtype=np.int64)

    def counts(self) -> dict[str, int]:
        """How many pairs each rule made (every rule listed, 0 when unused)."""
        out = dict.fromkeys(RULES, 0)
        for r in self.rules.values():
            out[r] += 1
        return out

    def report(self) -> str:
        """One line per rule used and per problem, for a CLI summary."""
        c = self.counts()
        lines = [f"matched {len(self.pairs)} of {len(self.pairs) + len(self.unmatched_set)} marker-set names: "
                 + ", ".join(f"{n} {r}" for r, n in c.items() if n)]
        renamed = [f"{c_}→{s}" for s, c_ in self.pairs.items() if self.rules[s] != "exact"]
        if renamed:
            lines.append("  by normalisation: " + ", ".join(renamed[:12]) + (" …" if len(renamed) > 12 else ""))
        if self.unmatched_set:
            lines.append("  not in the capture: " + ", ".join(self.unmatched_set))
        if self.ambiguous:
            lines.append("  ambiguous (not matched): " + "; ".join(f"{k}: {', '.join(v)}"
                                                                   for k, v in self.ambiguous.items()))
        return "\n".join(lines)


def match_labels(capture: Sequence[str], marker_set: Sequence[str]) -> LabelMatch:
    """Pair capture labels with marker-set names, trying the rules of :data:`RULES` in order.

    Parameters
    ----------
    capture : labels of the capture (``Trajectories.names``), unique
    marker_set : names of the marker set, unique

    A pair is made by the first rule under which the marker-set name's key and one capture label's
    key are equal and unique among the labels not matched yet on both sides.
    """
    left_set = [str(n) for n in marker_set]
    left_cap = [str(n) for n in capture]
    pairs: dict[str, str] = {}
    rules: dict[str, str] = {}
    ambiguous: dict[str, tuple[str, ...]] = {}
    for rule in RULES:
        by_cap: dict[str, list[str]] = {}
        for c in left_cap:
            by_cap.setdefault(_key(c, rule), []).append(c)
        by_set: dict[str, list[str]] = {}
        for s in left_set:
            by_set.setdefault(_key(s, rule), []).append(s)
        for key, names in by_set.items():
            caps = by_cap.get(key, [])
            if len(names) == 1 and len(caps) == 1:
                pairs[names[0]], rules[names[0]] = caps[0], rule
            elif caps and (len(names) > 1 or len(caps) > 1) and rule == RULES[-1]:
                ambiguous[key] = tuple(names) + tuple(caps)
        left_set = [s for s in left_set if s not in pairs]
        used = set(pairs.values())
        left_cap = [c for c in left_cap if c not in used]
    order = {n: i for i, n in enumerate(marker_set)}
    pairs = dict(sorted(pairs.items(), key=lambda kv: order[kv[0]]))
    return LabelMatch(pairs, {k: rules[k] for k in pairs}, tuple(left_set), tuple(left_cap), ambiguous)
