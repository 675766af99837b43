"""The encoder process of :class:`render.encoder.ProcessEncoder`: ``python -m render.encode_worker``.

Arguments: output path, fourcc, fps, width, height, then the names of the shared-memory frames.
Reads buffer indices (int32, -1 to finish) on stdin; writes ``opened 1|0``, ``free K``,
``closed N`` or ``error TEXT`` lines on its own copy of stdout (the real stdout is pointed at stderr,
so that nothing a library prints can garble the protocol).
"""

from __future__ import annotations

import os
import sys
from multiprocessing import shared_memory

import numpy as np

from render.encoder import INDEX


def _main(argv: list[str]) -> int:
    """The encoder process: attach the buffers, open the writer, encode every index received."""
    from multiprocessing import resource_tracker

    import cv2

    path, fourcc, fps, w, h, *names = argv
    w, h = int(w), int(h)
    out = os.fdopen(os.dup(1), "w", encoding="utf-8")  # the protocol's channel...
    os.dup2(2, 1)  # ...and whatever else writes to stdout goes to stderr
    sys.stdout = sys.stderr
    stdin = sys.stdin.buffer

    def say(text: str) -> None:
        out.write(text + "\n")
        out.flush()

    shms = []
    try:
        for name in names:
            shm = shared_memory.SharedMemory(name=name)
            # the parent owns the segments and unlinks them: keep this process's tracker off them
            resource_tracker.unregister(shm._name, "shared_memory")
            shms.append(shm)
        frames = [np.ndarray((h, w, 3), np.uint8, buffer=s.buf) for s in shms]
        writer = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*fourcc), float(fps), (w, h))
        say(f"opened {int(writer.isOpened())}")
        if not writer.isOpened():
            return 1
        bgr = np.empty((h, w, 3), np.uint8)
        n = 0
        while True:
            data = stdin.read(INDEX.size)
            if len(data) < INDEX.size:
                break  # the parent went away
            (k,) = INDEX.unpack(data)
            if k < 0:
                break
            cv2.cvtColor(frames[k], cv2.COLOR_RGB2BGR, dst=bgr)
            writer.write(bgr)
            n += 1
            say(f"free {k}")
        writer.release()
        del frames
        say(f"closed {n}")
        return 0
    except Exception as exc:  # noqa: BLE001 - reported to the renderer, which raises it as a VideoError
        say(f"error {type(exc).__name__}: {exc}".replace("\n", " "))
        return 1
    finally:
        for s in shms:
            s.close()


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
