"""The viewer inside Jupyter: a live :class:`~retarget.viewer.server.ViewerServer` in an IFrame.

The notebook kernel's event loop is busy running the notebook, which is why the server runs its own
loop in a background thread. Servers started here stay alive until :func:`stop_all` or the kernel
ends (they are daemon threads).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from mocap.markers import Trajectories
from mocap.motion import Motion
from mocap.rigs import Rig
from retarget.viewer.server import ViewerServer, serve

__all__ = ["show", "stop_all"]

_SERVERS: list[ViewerServer] = []


def show(paths: Sequence[str | Path | Motion | Trajectories | Rig], *, width: int | str = "100%", height: int = 520,
         port: int = 0, rig: str | None = None, out_dir: str | Path | None = None) -> Any:
    """Serve ``paths`` (as :func:`~retarget.viewer.server.serve`) and return an ``IPython.display.IFrame`` of it.

    The last expression of a cell displays it; ``show(...).src`` is the URL with the token.
    """
    from IPython.display import IFrame

    server = serve(list(paths), port=port, open_browser=False, rig=rig, out_dir=out_dir)
    _SERVERS.append(server)
    frame: Any = IFrame(server.url, width=width, height=height)
    frame.server = server  # a handle for the notebook: frame.server.stop()
    return frame


def stop_all() -> int:
    """Stop every server :func:`show` started; returns how many."""
    n = len(_SERVERS)
    while _SERVERS:
        _SERVERS.pop().stop()
    return n
