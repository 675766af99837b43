"""Where the C3D data section is and what it holds: points, analog words and frames, decided from the bytes.

The header and the parameters state the same counts two or three times (points: header word 2 and
``POINT:USED``; frames: header words 4–5, ``POINT:FRAMES``, ``POINT:LONG_FRAMES``,
``TRIAL:ACTUAL_START_FIELD``/``END_FIELD``; analog values per frame: header word 3 and
``ANALOG:USED`` × samples per frame). Real files let them disagree. Every combination of the stated
values is a candidate layout; the data section is padded to whole 512-byte blocks, so the right
layout is the one whose data end in the file's last block. The rules, in order:

1. a candidate whose data section ends in the file's last block (the file holds exactly it);
   among several, the first in the order of authority (parameters before the header) and then the
   most frames;
2. else the first candidate (in that order) whose frames all fit, with the most frames that fit
   (files may carry trailing blocks);
3. else, when at most one block or one frame of the stated data is missing at the end (an exporter
   that did not write its last block), the whole frames that are there;
4. else a :class:`~mocap.errors.FormatError` naming the data section, the frames and the bytes.

Whenever the stated values disagree, or a rule other than 1 with agreeing values decided, the
reader warns with every stated value and the chosen one (:class:`C3DLayoutWarning`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import product

from mocap.errors import FormatError
from mocap.io.c3d_params import BLOCK, Header, ParameterSection
from mocap.io.textfile import Source

__all__ = ["Layout", "frame_range", "solve_layout"]


@dataclass(frozen=True)
class Layout:
    """The decoded shape of the data section.

    ``n_points`` M, ``n_frames`` F, ``analog_words`` per frame (``analog_used × per_frame`` when
    the channels can be decoded), ``word`` 2 (INT16) or 4 (float), ``start`` byte of frame 0.
    """

    n_points: int
    n_frames: int
    analog_words: int
    analog_used: int
    analog_per_frame: int
    word: int
    start: int
    first_frame: int
    notes: tuple[str, ...]

    @property
    def frame_bytes(self) -> int:
        return (4 * self.n_points + self.analog_words) * self.word

    @property
    def analog_decodable(self) -> bool:
        return self.analog_used * self.analog_per_frame == self.analog_words


def _uint32_words(ps: ParameterSection, key: str) -> int | None:
    """A frame number stored as two 16-bit words (low, high), as TRIAL:ACTUAL_*_FIELD are."""
    v = ps.ints(key, unsigned=True)
    if v is None or v.size == 0:
        return None
    return int(v[0]) + (int(v[1]) << 16 if v.size > 1 else 0)


def frame_range(header: Header, ps: ParameterSection) -> tuple[int, dict[str, int]]:
    """(first frame number, the frame counts each source states) — header, POINT:FRAMES, LONG_FRAMES, TRIAL."""
    counts: dict[str, int] = {}
    first = header.first_frame
    if header.last_frame >= header.first_frame:
        counts["header frames " + f"{header.first_frame}-{header.last_frame}"] = (
            header.last_frame - header.first_frame + 1)
    frames = ps.get("POINT:FRAMES")
    if frames is not None:
        v = ps.floats("POINT:FRAMES") if frames.bytes_per_element == 4 else ps.ints("POINT:FRAMES", unsigned=True)
        if v is not None and v.size and math.isfinite(v[0]) and v[0] >= 0:
            counts["POINT:FRAMES"] = int(v[0])
    long_frames = ps.floats("POINT:LONG_FRAMES")
    if long_frames is not None and long_frames.size and math.isfinite(long_frames[0]) and long_frames[0] > 0:
        counts["POINT:LONG_FRAMES"] = int(long_frames[0])
    t0, t1 = _uint32_words(ps, "TRIAL:ACTUAL_START_FIELD"), _uint32_words(ps, "TRIAL:ACTUAL_END_FIELD")
    if t0 is not None and t1 is not None and t1 >= t0:
        counts[f"TRIAL:ACTUAL_START/END_FIELD {t0}-{t1}"] = t1 - t0 + 1
        first = t0
    return first, counts


def _candidates(header: Header, ps: ParameterSection) -> tuple[list[int], list[tuple[int, int, int]], list[int]]:
    """Point counts, (analog words, used, per frame) and word sizes, most authoritative first."""
    used = ps.scalar("POINT:USED", unsigned=True)
    points = [int(used)] if used is not None else []
    points += [header.points] if header.points not in points else []
    a_used = ps.scalar("ANALOG:USED", unsigned=True)
    a_used = int(a_used) if a_used is not None else None
    per_frame = [header.analog_samples_per_frame]
    p_rate, a_rate = ps.scalar("POINT:RATE") or header.frame_rate, ps.scalar("ANALOG:RATE")
    if a_rate and p_rate and p_rate > 0 and a_rate > 0:
        ratio = a_rate / p_rate
        if abs(ratio - round(ratio)) < 1e-3 and round(ratio) not in per_frame:
            per_frame.append(round(ratio))
    analog: list[tuple[int, int, int]] = []
    if a_used is not None:
        analog += [(a_used * k, a_used, k) for k in per_frame]
    if not any(w == header.analog_values_per_frame for w, _, _ in analog):
        k = header.analog_samples_per_frame
        used_guess = header.analog_values_per_frame // k if k and header.analog_values_per_frame % k == 0 else 0
        analog.append((header.analog_values_per_frame, used_guess, k))
    scale = ps.scalar("POINT:SCALE")
    scales = [scale] if scale is not None else []
    if scale is None or (header.scale < 0) != (scale < 0):  # the sign decides INT16 or float: try both
        scales.append(header.scale)
    words = [4 if s < 0 else 2 for s in scales if math.isfinite(s) and s != 0] or [2]
    return points, analog, list(dict.fromkeys(words))


def solve_layout(data: bytes, header: Header, ps: ParameterSection, source: Source) -> Layout:
    """The layout the bytes support; see the module docstring for the rules."""
    pblock = header.parameter_block
    if header.data_block <= pblock:
        raise FormatError(source, "header, data start block",
                          f"data block {header.data_block} is not after the parameter section (block {pblock})")
    start = (header.data_block - 1) * BLOCK
    size = len(data)
    first, counts = frame_range(header, ps)
    if not counts:
        raise FormatError(source, "header, frame range", f"last frame {header.last_frame} is before first frame "
                                                         f"{header.first_frame} and no parameter states a count")
    declared = sorted(set(counts.values()), reverse=True)
    points, analog, words = _candidates(header, ps)
    combos = list(product(words, points, analog))  # word size first: it is decided by the scale's sign
    last_block = math.ceil(size / BLOCK)

    def fb(c) -> int:
        w, m, (aw, _, _) = c
        return (4 * m + aw) * w

    chosen = None
    for c in combos:  # rule 1: the data end in the file's last block
        exact = [n for n in declared if fb(c) and start + n * fb(c) <= size
                 and math.ceil((start + n * fb(c)) / BLOCK) == last_block]
        if exact:
            chosen, n, rule = c, exact[0], 1
            break
    if chosen is None:
        for c in combos:  # rule 2: everything stated fits, trailing blocks allowed
            fits = [n for n in declared if start + n * fb(c) <= size]
            if fits:
                chosen, n, rule = c, fits[0], 2
                break
    if chosen is None:  # rule 3: the last block or frame is missing
        c = combos[0]
        need = min(declared)
        short = start + need * fb(c) - size
        if fb(c) and short <= max(BLOCK, fb(c)) and size > start:
            chosen, n, rule = c, (size - start) // fb(c), 3
        else:
            raise FormatError(source, "data section",
                              f"{need} frames × {fb(c)} bytes from block {header.data_block} need "
                              f"{start + need * fb(c)} bytes; the file has {size}")
    w, m, (aw, a_used, apf) = chosen
    notes = _notes(counts, n, rule, points, m, header, aw, a_used, apf, ps)
    return Layout(n_points=m, n_frames=n, analog_words=aw, analog_used=a_used, analog_per_frame=apf, word=w,
                  start=start, first_frame=first, notes=tuple(notes))


def _notes(counts, n, rule, points, m, header, aw, a_used, apf, ps) -> list[str]:
    """The warnings that say which stated values the data overruled."""
    notes = []
    stated = ", ".join(f"{k} says {v}" for k, v in counts.items())
    if rule == 3:
        notes.append(f"the data section is short: {stated}, but the file holds {n} whole frames; read {n}")
    elif len(set(counts.values())) > 1:
        notes.append(f"frame counts disagree ({stated}); the data section holds {n} frames; read {n}")
    if len(points) > 1:
        used = ps.scalar("POINT:USED", unsigned=True)
        notes.append(f"point counts disagree (header word 2 says {header.points}, POINT:USED says "
                     f"{int(used) if used is not None else 'nothing'}); the data section fits {m} points; read {m}")
    if aw != header.analog_values_per_frame:
        notes.append(f"analog values per frame disagree (header word 3 says {header.analog_values_per_frame}, "
                     f"ANALOG:USED {a_used} × {apf} samples per frame is {aw}); the data section fits {aw}")
    if ps.scalar("POINT:USED") is None and not ps.parameters:
        notes.append("the parameter section holds no parameters; the header's counts, scale and rate are used")
    return notes
