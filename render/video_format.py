"""Which codec and container a preview video gets, chosen from the output's extension.

Browsers play H.264 in MP4 (Chrome, Firefox, Safari, Edge, and Debian's ``chromium`` package) and
VP9 in WebM (all but old Safari); none plays MPEG-4 part 2 (``mp4v``), the only codec OpenCV's pip
wheels encode. So ``.mp4`` means H.264 through PyAV (FFmpeg's libx264), ``.webm`` means VP9
(libvpx-vp9), and ``mp4v`` through OpenCV is kept as a fallback only: asked for by name, or when
PyAV or its libx264 is missing, always with a :class:`VideoFormatWarning`.

Every PyAV format is 8-bit ``yuv420p`` (the only chroma layout every decoder plays), hence even frame
sizes, tagged BT.601 limited range: the matrix and range of OpenCV's ``RGB2YUV_I420`` conversion
the encoder uses, so players convert back to the rendered RGB.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

from render.errors import VideoError

__all__ = ["CODECS", "VideoFormat", "VideoFormatWarning", "pyav_codecs", "video_format"]


class VideoFormatWarning(UserWarning):
    """A video is written in a format most players cannot play (the ``mp4v`` fallback)."""


@dataclass(frozen=True)
class VideoFormat:
    """How a video is encoded.

    name : ``"h264"``, ``"vp9"`` or ``"mp4v"``
    backend : ``"pyav"`` (FFmpeg through PyAV) or ``"opencv"`` (``cv2.VideoWriter``)
    encoder : the FFmpeg encoder (``libx264``, ``libvpx-vp9``) or the OpenCV fourcc (``mp4v``)
    options : encoder options, ``(name, value)`` strings (FFmpeg's ``-crf``, ``-preset``, ...)
    container_options : muxer options (``movflags=+faststart``: the index at the front, so that a
        browser starts playing before the whole file has arrived)
    mime : the HTML ``<source type>`` of the file
    keyframe_seconds : at most this long between key frames (seeking in a player; the check after
        writing decodes the last such group)
    """

    name: str
    backend: str
    encoder: str
    container: str
    options: tuple[tuple[str, str], ...] = ()
    container_options: tuple[tuple[str, str], ...] = ()
    mime: str = ""
    keyframe_seconds: float = 2.0

    def __post_init__(self) -> None:
        if self.backend not in ("pyav", "opencv"):
            raise ValueError(f"VideoFormat.backend must be 'pyav' or 'opencv', got {self.backend!r}")
        if not self.keyframe_seconds > 0:
            raise ValueError(f"VideoFormat.keyframe_seconds must be positive, got {self.keyframe_seconds}")


#: The formats by name. x264's ``ultrafast`` preset is its cheapest: 11-14 CPU ms per 1280x720 preview
#: frame on the 2-core machine the benchmarks run on (``bench/render.py``; the renderer needs ~31 ms of the
#: two cores' time per frame), at ~9 Mb/s: half the size of ``mp4v``. ``superfast`` is ~4/3 of that time
#: for a quarter less size. libvpx's realtime mode at its fastest setting (``cpu-used 8``) takes about twice
#: x264's ultrafast time (``bench/render.py`` measures both).
CODECS: dict[str, VideoFormat] = {
    "h264": VideoFormat("h264", "pyav", "libx264", "mp4",
                        options=(("preset", "ultrafast"), ("crf", "23")),
                        container_options=(("movflags", "+faststart"),),
                        mime="video/mp4"),
    "vp9": VideoFormat("vp9", "pyav", "libvpx-vp9", "webm",
                       options=(("deadline", "realtime"), ("cpu-used", "8"), ("row-mt", "1"),
                                ("crf", "35"), ("b", "0")),
                       mime="video/webm"),
    "mp4v": VideoFormat("mp4v", "opencv", "mp4v", "mp4", mime="video/mp4"),
}

_BY_SUFFIX = {".mp4": ("h264", "mp4v"), ".webm": ("vp9",)}


def pyav_codecs() -> frozenset[str]:
    """The FFmpeg encoders the installed PyAV wheel carries (empty without PyAV)."""
    try:
        import av
    except ImportError:
        return frozenset()
    return frozenset(av.codecs_available)


def video_format(path: str | Path, codec: str | None = None) -> VideoFormat:
    """The :class:`VideoFormat` for writing ``path``: by its extension, or ``codec`` if given.

    ``.mp4`` -> H.264 (``mp4v`` if asked, or if PyAV or its libx264 is missing: with a
    :class:`VideoFormatWarning`), ``.webm`` -> VP9. Anything else is a :class:`VideoError` listing
    the choices.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    allowed = _BY_SUFFIX.get(suffix)
    if allowed is None:
        raise VideoError(f"{path.name}: a video must end in .mp4 (H.264) or .webm (VP9), got {suffix or 'no suffix'!r}")
    name = codec or allowed[0]
    if name not in allowed:
        raise VideoError(f"{path.name}: codec {name!r} does not go in a {suffix} file; "
                         f"choose one of {', '.join(allowed)}")
    fmt = CODECS[name]
    if fmt.backend == "pyav" and fmt.encoder not in pyav_codecs():
        if name != "h264":
            raise VideoError(f"{path.name}: PyAV with FFmpeg's {fmt.encoder} is needed for {suffix} videos "
                             f"(pip install av)")
        warnings.warn(f"{path.name}: PyAV with libx264 is not installed (pip install av): writing MPEG-4 part 2 "
                      f"('mp4v') through OpenCV, which browsers do not play", VideoFormatWarning, stacklevel=2)
        return CODECS["mp4v"]
    if name == "mp4v" and codec is not None:
        warnings.warn(f"{path.name}: 'mp4v' (MPEG-4 part 2) plays in VLC and ffmpeg but in no browser; "
                      f"H.264 is the default", VideoFormatWarning, stacklevel=2)
    return fmt
