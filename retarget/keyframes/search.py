"""The two searches for key frames on one segment between forced keys: greedy and optimal.

Feasibility is **not monotone** in the span's end (a longer span can be feasible when a shorter one
from the same key is not — even for plain linear interpolation of one coordinate), so neither search
assumes it. See :mod:`retarget.keyframes.extraction` for the methods and the cut-offs.
"""

from __future__ import annotations

import itertools

import numpy as np

from retarget.keyframes.span_errors import SpanErrors

__all__ = ["search_keys"]


# --- the two searches on one segment ---------------------------------------------------------------
def _greedy_segment(ev: SpanErrors, a: int, b: int, max_span: int, first_block: int = 16) -> list[int]:
    """Keys ``a … b``, each span pushed as far as a quick search finds it feasible.

    From key ``i`` the ends ``i+2 … i+first_block`` are tested together and, if one fails, the next
    key goes just before the first failure. If all pass, the span is doubled while it stays feasible
    and the last feasible end is then narrowed down between the last success and the first failure
    (eight ends tested per round). Every chosen span is checked on every frame, so the bound holds;
    because feasibility is not monotone the result is a good solution, not the fewest keys.
    """
    keys = [a]
    i = a
    while i < b:
        limit = min(b, i + max_span)
        js = np.arange(i + 2, min(i + first_block, limit) + 1)
        reach = i + 1
        if js.size:
            bad = np.flatnonzero(ev.edge_errors(i, js) > 1.0)
            reach = int(js[bad[0]]) - 1 if bad.size else int(js[-1])
            if not bad.size and reach < limit:
                good, step, fail = reach, first_block, None
                while fail is None and good < limit:
                    nxt = min(limit, good + step)
                    if ev.edge_errors(i, [nxt])[0] <= 1.0:
                        good = nxt
                        step *= 2
                    else:
                        fail = nxt
                while fail is not None and fail - good > 1:
                    cand = np.unique(np.linspace(good, fail, 10).round().astype(np.int64)[1:-1])
                    cand = cand[(cand > good) & (cand < fail)]
                    ok = ev.edge_errors(i, cand) <= 1.0
                    first_bad = np.flatnonzero(~ok)
                    if first_bad.size:
                        fail = int(cand[first_bad[0]])
                        prior = cand[:first_bad[0]]
                        good = int(prior[-1]) if prior.size else good
                    else:
                        good = int(cand[-1])
                reach = good
        keys.append(reach)
        i = reach
    return keys


def _root_cone_limits(root_xyz: np.ndarray, a: int, b: int, tolerance: float, max_span: int) -> np.ndarray:
    """Slerp: for each start ``i`` in ``[a, b)``, the last end ``j`` the root-translation cone allows.

    ``root_xyz (F, R, 3)`` world positions of the root joints, which slerp interpolates linearly: the
    reconstruction at ``k`` is ``x_i + (k − i)·v`` and must lie within ``τ`` of ``x_k`` per axis, so ``v``
    lies in the intersection of ``[(x_k − x_i ∓ τ)/(k − i)]`` over the interior frames. Once it is empty
    for the interior ``i+1 … m``, no span from ``i`` ending after ``m`` is feasible.
    """
    limits = np.full(b - a, b, dtype=np.int64)
    for i in range(a, b - 1):
        ks = np.arange(i + 1, min(b, i + max_span))  # interior frames of the longest span considered
        if ks.size == 0:
            continue
        d = (root_xyz[ks] - root_xyz[i]) / (ks - i)[:, None, None]
        r = tolerance / (ks - i)[:, None, None]
        lo = np.maximum.accumulate(d - r, axis=0)
        hi = np.minimum.accumulate(d + r, axis=0)
        empty = np.any(lo > hi, axis=(1, 2))
        if empty.any():
            limits[i - a] = int(ks[int(np.argmax(empty))])
    return limits


def _root_cubic_limits(root_xyz: np.ndarray, rate: float, a: int, b: int, tolerance: float,
                       max_span: int) -> np.ndarray:
    """Cubic: for each start ``i``, the last end ``j`` not ruled out for the root translation.

    Cubic Hermite makes the root's path over a span a cubic polynomial of time through ``x_i``. If no
    such cubic (whatever its other coefficients) can stay within ``τ`` per axis at the interior frames
    ``i+1 … m``, no span from ``i`` ending after ``m`` can be feasible, because longer spans keep those
    frames inside. The test used is sound but not sharp: a cubic has zero fourth divided difference on
    ``t_i`` and four interior frames ``k₁…k₄``, so ``|Σ wₙ xₙ| ≤ τ Σ_{n≥1} |wₙ|`` (the divided-difference
    weights ``w``) must hold; it is checked on frames spread at ¼, ½, ¾ and 1 of ``i+1 … m``.
    """
    limits = np.full(b - a, b, dtype=np.int64)
    for i in range(a, b - 1):
        m = np.arange(i + 5, min(b, i + max_span))  # last interior frame; needs 4 distinct interior frames
        if m.size == 0:
            continue
        L = (m - i).astype(float)
        ks = np.stack([i + np.maximum(np.rint(L * f).astype(np.int64), n + 1)
                       for n, f in enumerate((0.25, 0.5, 0.75, 1.0))], axis=1)
        ks = np.maximum.accumulate(ks, axis=1)
        ks[:, 1:] = np.maximum(ks[:, 1:], ks[:, :-1] + 1)
        ks = np.minimum(ks, m[:, None])
        ok = np.all(np.diff(ks, axis=1) > 0, axis=1)
        pts = np.concatenate([np.full((m.size, 1), i), ks], axis=1)  # (M, 5) frames
        t = pts / rate
        w = np.ones_like(t)
        for p in range(5):
            for q in range(5):
                if p != q:
                    w[:, p] /= (t[:, p] - t[:, q])
        x = root_xyz[pts]  # (M, 5, R, 3)
        dd = np.abs(np.einsum("mp,mprx->mrx", w, x))
        bound = tolerance * np.abs(w[:, 1:]).sum(axis=1)
        empty = ok & np.any(dd > bound[:, None, None] * (1 + 1e-9), axis=(1, 2))
        if empty.any():
            limits[i - a] = int(m[int(np.argmax(empty))])
    return limits


def _optimal_segment(ev: SpanErrors, a: int, b: int, max_span: int, greedy: list[int],
                     cone: np.ndarray | None, chunk: int = 8) -> list[int]:
    """Fewest keys ``a … b``: breadth-first search over the DAG of feasible spans.

    Layer ``L`` holds the frames first reached with ``L`` keys. Each frame is expanded once, towards
    every end not yet reached (within ``max_span`` and the root cut-off ``cone``), never stopping at
    the first infeasible span. The frames of a layer are expanded in chunks, farthest first: a chunk's
    candidate spans are screened together at probe frames, then checked on every frame start by start,
    so that ends already reached from a farther frame are not checked again. The search stops as
    soon as the segment's end is reached. Spans ``i → i+1`` and the greedy
    solution's spans are known to be feasible and added without a test.
    """
    n = b - a + 1
    big = np.iinfo(np.int64).max // 4
    count = np.full(n, big, dtype=np.int64)
    prev = np.full(n, -1, dtype=np.int64)
    count[0] = 1
    greedy_next = dict(itertools.pairwise(greedy))
    frontier = np.array([a], dtype=np.int64)
    level = 1
    while count[n - 1] >= big and frontier.size:
        nxt = level + 1
        for i in frontier:
            for j in (i + 1, greedy_next.get(int(i))):
                if j is not None and j <= b and count[j - a] > nxt:
                    count[j - a] = nxt
                    prev[j - a] = i
        order = frontier[::-1]
        for c0 in range(0, order.size, chunk):
            starts, ends = [], []
            for i in order[c0:c0 + chunk]:
                jmax = min(b, int(i) + max_span)
                if cone is not None:
                    jmax = min(jmax, int(cone[i - a]))
                if jmax < i + 2:
                    continue
                cand = np.arange(i + 2, jmax + 1)
                cand = cand[count[cand - a] > nxt]
                starts.append(np.full(cand.size, i))
                ends.append(cand)
            if not starts:
                continue
            si = np.concatenate(starts)
            ej = np.concatenate(ends)
            if si.size == 0:
                continue
            alive = ev.screen_edges(si, ej)
            # full checks start by start, skipping ends an earlier (farther) start already reached
            for i in order[c0:c0 + chunk]:
                sel = alive & (si == i)
                sel[sel] = count[ej[sel] - a] > nxt
                if not sel.any():
                    continue
                js = ej[sel]
                for j in js[ev.edge_errors(i, js) <= 1.0]:
                    if count[j - a] > nxt:
                        count[j - a] = nxt
                        prev[j - a] = i
                if count[n - 1] <= nxt:
                    break
            if count[n - 1] <= nxt:  # the end is reached: no later frame of this layer can do better
                break
        frontier = np.flatnonzero(count == nxt) + a
        level = nxt
    path = [b]
    while path[-1] != a:
        path.append(int(prev[path[-1] - a]))
    return path[::-1]


def search_keys(ev: SpanErrors, method: str, forced: np.ndarray, max_span: int,
            cone_xyz: np.ndarray | None, tolerance: float, interpolation: str = "slerp") -> tuple[np.ndarray, int]:
    """Keys over the whole clip, segment by segment between forced keys: ``(frames, greedy count)``."""
    keys: list[int] = [int(forced[0])]
    n_greedy = 1
    for a, b in itertools.pairwise(forced):
        a, b = int(a), int(b)
        g = _greedy_segment(ev, a, b, max_span)
        n_greedy += len(g) - 1
        if method == "optimal":
            cone = None
            if cone_xyz is not None:
                cone = (_root_cone_limits(cone_xyz, a, b, tolerance, max_span) if interpolation == "slerp"
                        else _root_cubic_limits(cone_xyz, ev.rate, a, b, tolerance, max_span))
            seg = _optimal_segment(ev, a, b, max_span, g, cone)
            if len(seg) > len(g):  # cannot happen: greedy's spans are in the graph
                seg = g
        else:
            seg = g
        keys.extend(seg[1:])
    return np.array(keys, dtype=np.int64), n_greedy

