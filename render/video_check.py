"""Checking a written video before it is renamed into place: the file must be what was rendered.

Encoders fail quietly: OpenCV's writer turns "No space left on device" into a log line, and a
container that was never closed has no index. So after writing, the file is opened again with PyAV
(FFmpeg's demuxer and decoder, independent of how it was written), and its packets are counted
(one per shown frame, for H.264, VP9 and MPEG-4 part 2), the frame size is compared, the last group
of pictures (from the last key frame, at most ``keyframe_seconds`` long) is decoded to the very last
frame, and an MP4 meant for streaming must have its index (``moov``) before the media (``mdat``).
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import Any, NamedTuple

from render.errors import VideoError

__all__ = ["VideoInfo", "check_video", "mp4_top_level_boxes"]


class VideoInfo(NamedTuple):
    n_frames: int
    width: int
    height: int
    fps: float


def mp4_top_level_boxes(path: str | Path, *, limit: int = 64) -> list[str]:
    """The types of the top-level boxes (atoms) of an MP4/MOV file, in file order (``ftyp``, ``moov``, ...).

    Stops at the end of the file, at a box that runs past it, or after ``limit`` boxes.
    """
    path = Path(path)
    size = path.stat().st_size
    boxes: list[str] = []
    with path.open("rb") as f:
        pos = 0
        while pos + 8 <= size and len(boxes) < limit:
            f.seek(pos)
            n, kind = struct.unpack(">I4s", f.read(8))
            if n == 1:  # a 64-bit size follows the type
                n = struct.unpack(">Q", f.read(8))[0]
            elif n == 0:  # the box runs to the end of the file
                n = size - pos
            if n < 8 or pos + n > size:
                boxes.append(kind.decode("latin-1") + "!truncated")
                break
            boxes.append(kind.decode("latin-1"))
            pos += n
    return boxes


def _open_error(path: Path, exc: BaseException) -> VideoError:
    return VideoError(f"{path.name}: the written video cannot be read back ({exc}); it is not kept")


def check_video(path: str | Path, *, frames: int | None = None, size: tuple[int, int] | None = None,
                index_first: bool = False) -> VideoInfo:
    """Re-open ``path`` and check it; returns its :class:`VideoInfo` (frames counted, not read from
    the container's header).

    Raises :class:`VideoError` naming the file and the problem when it cannot be opened, has no video
    stream, holds other than ``frames`` frames or ``size = (width, height)``, the last frame does
    not decode, or (``index_first``) an MP4's ``moov`` box does not come before its ``mdat``.
    """
    import av

    path = Path(path)
    try:
        container = av.open(str(path))
    except (av.error.FFmpegError, OSError) as exc:
        raise _open_error(path, exc) from None
    with container:
        if not container.streams.video:
            raise VideoError(f"{path.name}: the written file has no video stream; it is not kept")
        stream = container.streams.video[0]
        w, h = stream.codec_context.width, stream.codec_context.height
        rate = stream.average_rate or stream.base_rate or stream.guessed_rate
        count, group = 0, list[Any]()
        try:
            for packet in container.demux(stream):
                if packet.size == 0:  # the demuxer's end-of-stream marker
                    continue
                count += 1
                if packet.is_keyframe:
                    group = []
                group.append(packet)
            decoded = 0
            for last in [*group, None]:
                decoded += len(stream.codec_context.decode(last))
        except (av.error.FFmpegError, OSError) as exc:
            raise _open_error(path, exc) from None
    if frames is not None and count != frames:
        raise VideoError(f"{path.name}: {frames} frames were rendered but the file holds {count}; it is not kept")
    if decoded != len(group) or (count and not group):
        raise VideoError(f"{path.name}: the last {len(group)} frames decode to {decoded}; the file is damaged "
                         f"and not kept")
    if size is not None and (w, h) != tuple(size):
        raise VideoError(f"{path.name}: the file is {w}x{h}, the frames were {size[0]}x{size[1]}; it is not kept")
    if index_first:
        boxes = mp4_top_level_boxes(path)
        if "moov" not in boxes or "mdat" not in boxes or boxes.index("moov") > boxes.index("mdat"):
            raise VideoError(f"{path.name}: the MP4 index does not precede the media (boxes {boxes}); "
                             f"browsers would have to download it all before playing")
    return VideoInfo(count, int(w), int(h), float(rate) if rate else float("nan"))
