"""The two searches for key frames between forced keys: greedy and optimal, every segment at once.

Feasibility is **not monotone** in the span's end (a longer span can be feasible when a shorter one
from the same key is not — even for plain linear interpolation of one coordinate), so the optimal
search does not assume it. See :mod:`retarget.keyframes.extraction` for the methods and the cut-offs.

Forced keys split the clip into independent segments. Both searches advance every segment in the
same step, so that one call of the span evaluator serves all of them: the cost of a numpy call is
paid per step (tens of steps), not per segment and key (thousands), which is what dominated before.
"""

from __future__ import annotations

import numpy as np

from retarget.keyframes.span_errors import SpanErrors

__all__ = ["search_keys"]

#: Spans screened and checked per call of the evaluator (bounds the temporary arrays of cubic tangents).
_PAIRS = 4096


def _feasible(ev: SpanErrors, i: np.ndarray, j: np.ndarray, owner: np.ndarray | None = None) -> np.ndarray:
    """Which spans ``i → j`` are feasible: screened at probe frames, survivors checked on every frame.

    In chunks of :data:`_PAIRS` spans; spans ``i → i+1`` are feasible without a test. With ``owner``
    (a group per span: the greedy search's segments) only the ends before the group's first screened
    failure are checked in full, the others are reported infeasible: the greedy needs the first one.
    """
    ok = j - i <= 1
    idx = np.flatnonzero(~ok)
    chunks = []
    for s in range(0, idx.size, _PAIRS):
        sl = idx[s:s + _PAIRS]
        ctx = ev.edge_context(i[sl], j[sl])  # cubic tangents: fitted once for the screen and the full check
        ok[sl] = ev.screen_edges(i[sl], j[sl], ctx=ctx)
        chunks.append((sl, ctx))
    if owner is not None:
        first = np.full(int(owner.max(initial=-1)) + 1, np.iinfo(np.int64).max)
        np.minimum.at(first, owner[~ok], j[~ok])
        ok[ok & (j >= first[owner])] = False
    for sl, ctx in chunks:
        sub = np.flatnonzero(ok[sl])
        if sub.size:
            sub_ctx = None if ctx is None else (ctx[0].take(sub), ctx[1].take(sub))
            ok[sl[sub]] = ev.edge_errors(i[sl[sub]], j[sl[sub]], sub_ctx) <= 1.0
    return ok


def _ranges(starts: np.ndarray, stops: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(owner, value)``: every integer of ``[starts[n], stops[n]]`` with the index ``n`` it came from."""
    n = np.maximum(stops - starts + 1, 0)
    owner = np.repeat(np.arange(starts.size), n)
    first = np.cumsum(n) - n
    return owner, starts[owner] + (np.arange(int(n.sum())) - first[owner])


# --- greedy ------------------------------------------------------------------------------------------
def _greedy(ev: SpanErrors, forced: np.ndarray, max_span: int, block: int = 24) -> np.ndarray:
    """Keys of every segment, each span pushed to just before the first infeasible end.

    From key ``i`` the ends ``i+2 … i+block`` are tested together; while all of them are feasible the
    window doubles (only the new ends are tested). The next key goes before the first failure (or at
    the segment's end or ``max_span``). Every chosen span is checked on every frame, so the bound holds;
    because feasibility is not monotone the result is a good solution, not the fewest keys.
    """
    cur = forced[:-1].astype(np.int64).copy()
    end = forced[1:].astype(np.int64)
    tested = cur + 1  # every end up to here is feasible from cur
    window = np.full(cur.size, block, dtype=np.int64)
    keys = [forced.astype(np.int64)]
    active = cur < end
    while active.any():
        seg = np.flatnonzero(active)
        limit = np.minimum(end[seg], cur[seg] + max_span)
        hi = np.minimum(limit, cur[seg] + window[seg])
        owner, j = _ranges(tested[seg] + 1, hi)
        ok = _feasible(ev, cur[seg][owner], j, owner)
        fail = np.full(seg.size, np.iinfo(np.int64).max)
        np.minimum.at(fail, owner[~ok], j[~ok])
        failed = fail < np.iinfo(np.int64).max
        reach = np.where(failed, fail - 1, hi)
        done = failed | (hi >= limit)
        tested[seg] = np.where(done, reach, hi)
        window[seg] = np.where(done, block, 2 * window[seg])
        moved = seg[done]
        cur[moved] = reach[done]
        tested[moved] = cur[moved] + 1
        keys.append(cur[moved][cur[moved] < end[moved]])
        active = cur < end
    return np.unique(np.concatenate(keys))


# --- optimal -----------------------------------------------------------------------------------------
def _reach(ev: SpanErrors, i: np.ndarray, j: np.ndarray, n_frames: int) -> np.ndarray:
    """``(n_frames,)``: per end ``j``, the farthest start ``i`` of a feasible candidate span (−1: none).

    One feasible span per end is all a breadth-first layer needs, so the candidates of each end are
    tried farthest start first, in rounds of 1, 2, 4 … starts per end; an end stops being tried as
    soon as one of its spans is feasible (most ends are settled by their first one or two starts).
    """
    best = np.full(n_frames, -1, dtype=np.int64)
    if j.size == 0:
        return best
    order = np.lexsort((-i, j))  # by end, then farthest start first
    i, j = i[order], j[order]
    first = np.flatnonzero(np.r_[True, j[1:] != j[:-1]])
    rank = np.arange(j.size) - np.repeat(first, np.diff(np.r_[first, j.size]))
    lo, width = 0, 1
    while lo <= int(rank.max()):
        sel = np.flatnonzero((rank >= lo) & (rank < lo + width))
        sel = sel[best[j[sel]] < 0]
        if sel.size:
            ok = _feasible(ev, i[sel], j[sel])
            np.maximum.at(best, j[sel[ok]], i[sel[ok]])
        lo, width = lo + width, 2 * width
    return best


def _optimal(ev: SpanErrors, forced: np.ndarray, max_span: int, cone: np.ndarray | None) -> np.ndarray:
    """Fewest keys in every segment: breadth-first search over the DAG of feasible spans, all segments at once.

    Layer ``L`` holds the frames first reached with ``L`` keys from their segment's start. Each frame is
    expanded once, towards every end of its segment not reached yet (within ``max_span`` and the root
    cut-off ``cone``: ``cone[i]`` the last end allowed from ``i``), never stopping at the first infeasible
    span; the candidate spans of a layer are screened at probe frames and the survivors checked on every
    frame, for all segments together. A segment stops when its end is reached. Among the starts of a
    layer reaching the same end, the farthest is kept.
    """
    F = ev.n_frames
    big = np.iinfo(np.int64).max // 4
    seg_of = np.clip(np.searchsorted(forced, np.arange(F), side="right") - 1, 0, forced.size - 2)
    seg_end = forced[1:][seg_of]  # (F,) the end of the segment a frame starts spans in
    count = np.full(F, big, dtype=np.int64)  # keys needed to reach a frame from its segment's start
    prev = np.full(F, -1, dtype=np.int64)
    frontier = forced[:-1].astype(np.int64)
    level = 1
    while frontier.size:
        jmax = np.minimum(seg_end[frontier], frontier + max_span)
        if cone is not None:
            jmax = np.minimum(jmax, np.maximum(cone[frontier], frontier + 1))
        owner, j = _ranges(frontier + 1, jmax)
        i = frontier[owner]
        fresh = count[j] > level + 1
        best = _reach(ev, i[fresh], j[fresh], F)
        reached = np.flatnonzero(best >= 0)
        count[reached] = level + 1
        prev[reached] = best[reached]
        level += 1
        nxt = reached[~np.isin(reached, forced)]
        frontier = nxt[count[seg_end[nxt]] >= big]  # segments whose end is reached stop
    keys = [int(f) for f in forced]
    for a, b in zip(forced[:-1], forced[1:]):
        f = int(b)
        while f != a:
            f = int(prev[f])
            keys.append(f)
    return np.unique(np.array(keys, dtype=np.int64))


def _root_cone_limits(root_xyz: np.ndarray, a: int, b: int, tolerance: float, max_span: int) -> np.ndarray:
    """Slerp: for each start ``i`` in ``[a, b)``, the last end ``j`` the root-translation cone allows.

    ``root_xyz (F, R, 3)`` world positions of the root joints, which slerp interpolates linearly: the
    reconstruction at ``k`` is ``x_i + (k − i)·v`` and must lie within ``τ`` of ``x_k`` per axis, so ``v``
    lies in the intersection of ``[(x_k − x_i ∓ τ)/(k − i)]`` over the interior frames. Once it is empty
    for the interior ``i+1 … m``, no span from ``i`` ending after ``m`` is feasible.
    """
    limits = np.full(b - a, b, dtype=np.int64)
    n = min(b - a - 1, max_span - 1)  # the most interior frames a span from the segment can have
    if n < 1:
        return limits
    i = np.arange(a, b - 1)[:, None]  # (S, 1) starts; (S, n) their interior frames i+1 … i+n
    step = np.arange(1, n + 1)[None, :]
    ks = i + step
    inside = ks < np.minimum(b, i + max_span)
    x = root_xyz[np.minimum(ks, b)]  # (S, n, R, 3)
    d = (x - root_xyz[i[:, 0]][:, None]) / step[..., None, None]
    r = tolerance / step[..., None, None]
    lo = np.maximum.accumulate(np.where(inside[..., None, None], d - r, -np.inf), axis=1)
    hi = np.minimum.accumulate(np.where(inside[..., None, None], d + r, np.inf), axis=1)
    empty = np.any(lo > hi, axis=(2, 3)) & inside
    hit = empty.any(axis=1)
    limits[:-1][hit] = ks[hit, np.argmax(empty[hit], axis=1)]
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
    starts = np.arange(a, b - 1)
    # every (start i, last interior frame m) pair with i + 5 ≤ m < min(b, i + max_span), all starts at once
    n = np.maximum(np.minimum(b, starts + max_span) - (starts + 5), 0)
    if n.sum() == 0:
        return limits
    owner = np.repeat(np.arange(starts.size), n)
    i = starts[owner]
    m = i + 5 + (np.arange(int(n.sum())) - (np.cumsum(n) - n)[owner])
    L = (m - i).astype(float)
    ks = np.stack([i + np.maximum(np.rint(L * f).astype(np.int64), q + 1)
                   for q, f in enumerate((0.25, 0.5, 0.75, 1.0))], axis=1)
    ks = np.maximum.accumulate(ks, axis=1)
    ks[:, 1:] = np.maximum(ks[:, 1:], ks[:, :-1] + 1)
    ks = np.minimum(ks, m[:, None])
    ok = np.all(np.diff(ks, axis=1) > 0, axis=1)
    pts = np.concatenate([i[:, None], ks], axis=1)  # (M, 5) frames
    t = pts / rate
    w = np.ones_like(t)
    for p in range(5):
        for q in range(5):
            if p != q:
                w[:, p] /= (t[:, p] - t[:, q])
    dd = np.abs(np.einsum("mp,mprx->mrx", w, root_xyz[pts]))
    bound = tolerance * np.abs(w[:, 1:]).sum(axis=1)
    empty = ok & np.any(dd > bound[:, None, None] * (1 + 1e-9), axis=(1, 2))
    first = np.full(starts.size, b, dtype=np.int64)
    np.minimum.at(first, owner[empty], m[empty])  # m grows with the pair index: the first empty one
    limits[:-1] = first
    return limits


def _cone(cone_xyz, ev: SpanErrors, forced: np.ndarray, tolerance: float, interpolation: str,
          max_span: int) -> np.ndarray:
    """``(F,)``: the last end the root-translation cut-off allows from each start (the segment's end if none)."""
    limits = np.full(ev.n_frames, ev.n_frames - 1, dtype=np.int64)
    for a, b in zip(forced[:-1], forced[1:]):
        a, b = int(a), int(b)
        limits[a:b] = (_root_cone_limits(cone_xyz, a, b, tolerance, max_span) if interpolation == "slerp"
                       else _root_cubic_limits(cone_xyz, ev.rate, a, b, tolerance, max_span))
    return limits


def search_keys(ev: SpanErrors, method: str, forced: np.ndarray, max_span: int,
                cone_xyz: np.ndarray | None, tolerance: float, interpolation: str = "slerp") -> tuple[np.ndarray, int]:
    """Keys over the whole clip, every segment between forced keys searched at once: ``(frames, greedy count)``.

    ``cone_xyz (F, R, 3)`` root positions for the optimal search's cut-off (None: no cut-off; the
    polynomial test of ``interpolation``, a line for slerp, a cubic otherwise).
    """
    forced = np.unique(np.asarray(forced, dtype=np.int64))
    if forced.size < 2:
        return forced, int(forced.size)
    greedy = _greedy(ev, forced, max_span)
    if method != "optimal":
        return greedy, int(greedy.size)
    cone = None if cone_xyz is None else _cone(cone_xyz, ev, forced, tolerance, interpolation, max_span)
    best = _optimal(ev, forced, max_span, cone)
    if best.size > greedy.size:  # cannot happen: greedy's spans are in the graph
        best = greedy
    return best, int(greedy.size)
