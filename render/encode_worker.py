"""The encoder process of :class:`render.encoder.ProcessEncoder`: ``python -m render.encode_worker JOB``.

``JOB`` is JSON: output ``path``, ``format`` (a :class:`render.video_format.VideoFormat` as a dict),
``fps``, ``width``, ``height`` and the names of the shared-memory ``buffers``. Reads buffer indices
(int32, -1 to finish) on stdin; writes ``opened 1|0``, ``free K``, ``closed N`` or
``error ERRNO TEXT`` lines (ERRNO 0 when the error is not an OS error) on its own copy of stdout
(the real stdout is pointed at stderr, so that nothing a library prints can garble the protocol).
"""

from __future__ import annotations

import contextlib
import json
import os
import sys
from multiprocessing import shared_memory

import numpy as np

from render.encoder import INDEX
from render.frame_sink import FrameSink, open_sink
from render.video_format import VideoFormat


def _format(d: dict) -> VideoFormat:
    d = dict(d)
    for key in ("options", "container_options"):
        d[key] = tuple(tuple(kv) for kv in d[key])
    return VideoFormat(**d)


def _encode(stdin, frames: list[np.ndarray], sink: FrameSink, say) -> int:
    """Encode every index received until -1 (or the parent goes away); returns the count."""
    n = 0
    while True:
        data = stdin.read(INDEX.size)
        if len(data) < INDEX.size:
            return n  # the parent went away
        (k,) = INDEX.unpack(data)
        if k < 0:
            return n
        sink.write(frames[k])
        n += 1
        say(f"free {k}")


def _main(argv: list[str]) -> int:
    """The encoder process: attach the buffers, open the encoder, encode every index received."""
    from multiprocessing import resource_tracker

    job = json.loads(argv[0])
    w, h = int(job["width"]), int(job["height"])
    out = os.fdopen(os.dup(1), "w", encoding="utf-8")  # the protocol's channel...
    os.dup2(2, 1)  # ...and whatever else writes to stdout goes to stderr
    sys.stdout = sys.stderr

    def say(text: str) -> None:
        out.write(text.replace("\n", " ") + "\n")
        out.flush()

    shms = []
    opened = False
    sink: FrameSink | None = None
    try:
        for name in job["buffers"]:
            shm = shared_memory.SharedMemory(name=name)
            # the parent owns the segments and unlinks them: keep this process's tracker off them
            resource_tracker.unregister(getattr(shm, "_name"), "shared_memory")  # noqa: B009 - private name
            shms.append(shm)
        frames = [np.ndarray((h, w, 3), np.uint8, buffer=s.buf) for s in shms]
        sink = open_sink(job["path"], _format(job["format"]), float(job["fps"]), (w, h))
        opened = True
        say("opened 1")
        n = _encode(sys.stdin.buffer, frames, sink, say)
        opened_sink, sink = sink, None  # closing: a failure now must not abort() it again
        opened_sink.close()
        del frames
        say(f"closed {n}")
        return 0
    except Exception as exc:  # noqa: BLE001 - every failure is reported to the renderer (a VideoError there)
        if sink is not None:
            sink.abort()
        if not opened:
            say("opened 0")
        errno = exc.errno if isinstance(exc, OSError) and isinstance(exc.errno, int) else 0
        say(f"error {errno} {type(exc).__name__}: {exc}")
        return 1
    finally:
        for s in shms:
            with contextlib.suppress(BufferError):  # a view survives in a traceback: exiting frees it
                s.close()


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
