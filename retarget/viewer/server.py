"""The viewer's local web server (aiohttp): the page, its assets, the scene, and a WebSocket per tab.

Safety, as Jupyter does it: the server binds 127.0.0.1 unless told otherwise; a random token
(:func:`secrets.token_urlsafe`, 192 bits) is the first segment of every path — ``/TOKEN/``,
``/TOKEN/static/three.module.js``, ``/TOKEN/ws`` — and anything else is refused with 403 before
routing (a path segment rather than a query parameter, so that the ES modules' relative imports keep
it). The ``Host`` header must name this server (DNS rebinding), and a WebSocket's ``Origin``, when
present, too. Only the files given, the page's own assets and files this server saved are served.
Each WebSocket is a session with its own editable copies of the motions; closing the tab ends it.
A message that is malformed or too long is answered with an error and changes nothing.

The server runs its event loop in a background thread (so that a notebook, whose own loop is busy,
can hold one). Drag solves (a few milliseconds) run on that loop; keys, undo and saves in a small
thread pool.
"""

from __future__ import annotations

import asyncio
import hmac
import json
import logging
import os
import secrets
import threading
import time
import webbrowser
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Self

import numpy as np
from aiohttp import WSMsgType, web

from mocap.errors import MocapError, SpecificationError
from mocap.markers import Trajectories
from mocap.motion import Motion
from mocap.rigs import Rig
from retarget.viewer.posing import PoseEditor
from retarget.viewer.protocol import MAX_MESSAGE_CHARS, ProtocolError, parse_message
from retarget.viewer.scene import Scene, actor_json, load_scene, scene_json

__all__ = ["ViewerError", "ViewerServer", "find_three", "serve"]

log = logging.getLogger(__name__)

#: page assets shipped in ``retarget/viewer/static``
PAGE_FILES = {"index.html": "text/html", "viewer.js": "text/javascript", "viewer.css": "text/css"}
#: three.js files served from the npm package, by the name the page imports them as
THREE_FILES = {"three.module.js": "build/three.module.js", "three.core.js": "build/three.core.js",
               "OrbitControls.js": "examples/jsm/controls/OrbitControls.js"}


class ViewerError(MocapError):
    """The viewer cannot start (three.js missing, port taken, nothing to show)."""


def find_three() -> Path:
    """The folder of the ``three`` npm package: ``$RETARGET_THREE_DIR``, else ``.cache/three`` of the checkout.

    ``./dev.sh setup`` installs it there (``npm install three``); there is no CDN fallback on purpose
    (the viewer must work offline and load nothing from elsewhere).
    """
    candidates = []
    if os.environ.get("RETARGET_THREE_DIR"):
        candidates.append(Path(os.environ["RETARGET_THREE_DIR"]))
    root = Path(__file__).resolve().parents[2]
    candidates += [root / ".cache/three/node_modules/three", Path.cwd() / ".cache/three/node_modules/three"]
    for c in candidates:
        if all((c / rel).is_file() for rel in THREE_FILES.values()):
            return c
    raise ViewerError("three.js not found (looked in " + ", ".join(str(c) for c in candidates) + "); run "
                      "./dev.sh setup, or npm install --prefix .cache/three three, or set RETARGET_THREE_DIR")


@dataclass(eq=False)
class _Session:
    """One tab: an editor per actor, made on the first edit."""

    scene: Scene
    ws: web.WebSocketResponse
    editors: dict[int, PoseEditor] = field(default_factory=dict)

    def editor(self, actor: int) -> PoseEditor:
        if actor >= len(self.scene.actors):
            raise ProtocolError(f"actor {actor} does not exist; there are {len(self.scene.actors)}")
        a = self.scene.actors[actor]
        if a.motion is None or a.motion.skeleton.n_dofs == 0:
            raise ProtocolError(f"actor {actor} ({a.name}) has no skeleton to pose")
        if actor not in self.editors:
            self.editors[actor] = PoseEditor(a.motion)
        return self.editors[actor]


class ViewerServer:
    """A running viewer: ``start()``, ``url`` (token included), ``stop()``; also a context manager.

    Parameters
    ----------
    scene : what to show (:func:`retarget.viewer.scene.load_scene`)
    host : address to bind (127.0.0.1: this machine only)
    port : 0 picks a free port
    out_dir : where edited motions are saved (default: beside each actor's file, else the cwd)
    """

    def __init__(self, scene: Scene, *, host: str = "127.0.0.1", port: int = 0, out_dir: Path | None = None) -> None:
        self.scene = scene
        self.host = host
        self.port = port
        self.out_dir = out_dir
        self.token = secrets.token_urlsafe(24)
        self._three = find_three()
        self._scene_bytes = json.dumps(scene_json(scene), allow_nan=False).encode()
        self._saved: dict[str, Path] = {}
        self._sessions: set[_Session] = set()
        self._pool = ThreadPoolExecutor(max_workers=2, thread_name_prefix="viewer-solve")
        self._loop: asyncio.AbstractEventLoop | None = None
        self._runner: web.AppRunner | None = None
        self._thread: threading.Thread | None = None
        self._stopped = threading.Event()
        self._ready = threading.Event()
        self._error: BaseException | None = None

    # -- life cycle ----------------------------------------------------------------------------
    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/{self.token}/"

    @property
    def session_count(self) -> int:
        """Open tabs (WebSocket sessions)."""
        return len(self._sessions)

    def start(self) -> Self:
        """Bind and serve in a background thread; returns when the port is open."""
        self._thread = threading.Thread(target=self._run, name="viewer-server", daemon=True)
        self._thread.start()
        self._ready.wait(30)
        if self._error is not None:
            raise ViewerError(f"cannot serve on {self.host}:{self.port}: {self._error}") from self._error
        return self

    def stop(self) -> None:
        """Close every session and the port; idempotent."""
        if self._loop is not None and self._thread is not None and self._thread.is_alive():
            asyncio.run_coroutine_threadsafe(self._shutdown(), self._loop).result(30)
            self._thread.join(30)
        self._pool.shutdown(wait=False, cancel_futures=True)
        self._stopped.set()

    def wait(self, timeout: float | None = None) -> bool:
        """Block until :meth:`stop` (or ``timeout`` seconds); True if stopped."""
        return self._stopped.wait(timeout)

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _run(self) -> None:
        self._loop = asyncio.new_event_loop()
        try:
            self._loop.run_until_complete(self._startup())
        except OSError as exc:  # the port is taken, the address cannot be bound
            self._error = exc
            if self._runner is not None:
                self._loop.run_until_complete(self._runner.cleanup())
            self._loop.close()
            self._ready.set()
            return
        self._ready.set()
        self._loop.run_forever()
        self._loop.close()

    async def _startup(self) -> None:
        app = web.Application(middlewares=[self._guard], client_max_size=64 * 1024)
        t = f"/{self.token}"
        app.router.add_get(t + "/", self._index)
        app.router.add_get(t + "/static/{name}", self._static)
        app.router.add_get(t + "/scene.json", self._scene)
        app.router.add_get(t + "/files/{index}", self._file)
        app.router.add_get(t + "/saved/{name}", self._saved_file)
        app.router.add_get(t + "/ws", self._websocket)
        self._runner = web.AppRunner(app, access_log=None, handle_signals=False)
        await self._runner.setup()
        site = web.TCPSite(self._runner, self.host, self.port)
        await site.start()
        server: Any = site._server  # the bound asyncio.Server: it knows the port 0 became
        self.port = int(server.sockets[0].getsockname()[1])

    async def _shutdown(self) -> None:
        for session in list(self._sessions):  # open tabs would hold the cleanup for its whole timeout
            await session.ws.close(code=1001, message=b"viewer stopped")
        if self._runner is not None:
            await self._runner.cleanup()
        assert self._loop is not None
        self._loop.call_soon(self._loop.stop)

    # -- HTTP ----------------------------------------------------------------------------------
    def _allowed_host(self, value: str | None) -> bool:
        if value is None:
            return False
        if self.host not in ("127.0.0.1", "localhost", "::1"):
            return True  # bound for other machines on purpose: they use their own names; the token still rules
        hosts = {f"127.0.0.1:{self.port}", f"localhost:{self.port}", f"[::1]:{self.port}", f"{self.host}:{self.port}"}
        return value.lower() in hosts

    @web.middleware
    async def _guard(self, request: web.Request, handler: Any) -> web.StreamResponse:
        first = request.path.lstrip("/").split("/", 1)[0]
        if not hmac.compare_digest(first.encode(), self.token.encode()):
            return web.Response(status=403, text="403: this viewer needs the URL with its token\n")
        if not self._allowed_host(request.headers.get("Host")):
            return web.Response(status=403, text="403: unexpected Host header\n")
        origin = request.headers.get("Origin")
        if origin is not None and not self._allowed_host(origin.split("://", 1)[-1]):
            return web.Response(status=403, text="403: cross-origin request\n")
        response = await handler(request)
        response.headers["Cache-Control"] = "no-store"
        response.headers["X-Content-Type-Options"] = "nosniff"
        response.headers["Referrer-Policy"] = "no-referrer"  # the token must not leak through a Referer
        return response

    async def _index(self, request: web.Request) -> web.Response:
        return self._page_file("index.html")

    def _page_file(self, name: str) -> web.Response:
        data = resources.files("retarget.viewer").joinpath("static", name).read_bytes()
        return web.Response(body=data, content_type=PAGE_FILES[name], charset="utf-8")

    async def _static(self, request: web.Request) -> web.Response:
        name = request.match_info["name"]
        if name in PAGE_FILES:
            return self._page_file(name)
        if name in THREE_FILES:
            body = (self._three / THREE_FILES[name]).read_bytes()
            return web.Response(body=body, content_type="text/javascript", charset="utf-8")
        raise web.HTTPNotFound()

    async def _scene(self, request: web.Request) -> web.Response:
        return web.Response(body=self._scene_bytes, content_type="application/json")

    async def _file(self, request: web.Request) -> web.FileResponse:
        try:
            index = int(request.match_info["index"])
        except ValueError:
            raise web.HTTPNotFound() from None
        if not 0 <= index < len(self.scene.files):
            raise web.HTTPNotFound()
        return web.FileResponse(self.scene.files[index])

    async def _saved_file(self, request: web.Request) -> web.FileResponse:
        path = self._saved.get(request.match_info["name"])
        if path is None:
            raise web.HTTPNotFound()
        return web.FileResponse(path)

    # -- WebSocket -----------------------------------------------------------------------------
    async def _websocket(self, request: web.Request) -> web.WebSocketResponse:
        # aiohttp closes the socket above its own limit; below it our parser answers with an error
        ws = web.WebSocketResponse(max_msg_size=16 * MAX_MESSAGE_CHARS, heartbeat=30.0)
        await ws.prepare(request)
        session = _Session(self.scene, ws)
        self._sessions.add(session)
        try:
            async for msg in ws:
                if msg.type in (WSMsgType.ERROR, WSMsgType.CLOSE, WSMsgType.CLOSING):
                    break
                reply = await self._reply(session, msg.data if msg.type == WSMsgType.TEXT else b"")
                await ws.send_str(json.dumps(reply, allow_nan=False))
        finally:
            self._sessions.discard(session)
        return ws

    async def _reply(self, session: _Session, data: Any) -> dict:
        request_id = None
        try:
            req = parse_message(data)
            request_id = req.get("id")
            if req["type"] in ("drag", "ping", "frame"):
                # milliseconds of work: a hop to another thread would cost more than it saves
                reply = self._handle(session, req)
            else:  # keys, undo and saving touch whole motions and files
                reply = await asyncio.get_running_loop().run_in_executor(self._pool, self._handle, session, req)
        except (MocapError, ValueError) as exc:
            reply = {"type": "error", "message": str(exc)[:500]}
        except Exception as exc:  # a bug must cost one message, never the server
            log.exception("viewer: message failed")
            reply = {"type": "error", "message": f"internal error: {type(exc).__name__}"}
        if request_id is not None:
            reply["id"] = request_id
        return reply

    def _handle(self, session: _Session, req: dict) -> dict:
        kind = req["type"]
        if kind == "ping":
            return {"type": "pong"}
        actor = req["actor"]
        editor = session.editor(actor)
        if kind == "drag":
            return self._drag(actor, editor, req)
        if kind == "frame":
            editor.check_frame(req["frame"])
            w = editor.working
            if w is not None and w[0] != req["frame"]:
                editor.discard_working()
            return {"type": "ack", "actor": actor}
        if kind == "key":
            changed = editor.set_key(req["frame"], blend=req["blend"])
            return self._motion_reply(actor, editor, changed=changed)
        if kind == "undo":
            undone = editor.undo()
            return self._motion_reply(actor, editor, undone=undone)
        if kind == "save":
            return self._save(actor, editor, req["format"])
        raise ProtocolError(f"unhandled message type {kind!r}")

    def _drag(self, actor: int, editor: PoseEditor, req: dict) -> dict:
        sk = editor.skeleton
        if req["joint"] >= sk.n_joints:
            raise ProtocolError(f"drag: joint {req['joint']} is outside 0..{sk.n_joints - 1}")
        if req["phase"] == "begin":
            editor.begin_drag(req["frame"], req["joint"], [p for p in req["pins"] if p < sk.n_joints])
        t0 = time.perf_counter()
        result = editor.drag_to(np.array(req["target"]), final=req["phase"] == "end")
        seconds = time.perf_counter() - t0
        return {"type": "pose", "actor": actor, "frame": req["frame"], "joint": req["joint"],
                "positions": np.round(result.positions.ravel(), 7).tolist(), "q": result.q.tolist(),
                "distance_mm": result.distance * 1e3, "pin_error_mm": result.pin_error * 1e3,
                "violations": int(sk.limit_violations(result.q)), "iterations": result.iterations,
                "solve_ms": seconds * 1e3}

    def _motion_reply(self, actor: int, editor: PoseEditor, **extra: Any) -> dict:
        a = self.scene.actors[actor]
        positions = editor.edited_motion().joint_positions()
        out = {"type": "motion", "actor": actor, "positions": actor_json(a, positions)["positions"],
               "keys": editor.keys, "working": None, **extra}
        w = editor.working
        if w is not None:
            x, _ = editor.model(w[1])
            out["working"] = {"frame": w[0], "positions": np.round(x.ravel(), 7).tolist()}
        return out

    def _save(self, actor: int, editor: PoseEditor, fmt: str) -> dict:
        a = self.scene.actors[actor]
        folder = self.out_dir or (a.sources[0].parent if a.sources else Path.cwd())
        path = editor.save(Path(folder) / f"{a.name}_edited.{fmt}")
        self._saved[path.name] = path
        return {"type": "saved", "actor": actor, "file": path.name, "path": str(path), "url": f"saved/{path.name}",
                "keys": editor.keys}


def serve(paths: Sequence[str | Path | Motion | Trajectories | Rig], *, port: int = 0, open_browser: bool = True,
          host: str = "127.0.0.1", rig: str | None = None, out_dir: str | Path | None = None) -> ViewerServer:
    """Read ``paths`` (files, or in-memory Motion / Trajectories), start a :class:`ViewerServer`, open a tab.

    Returns the running server; ``server.url`` has the token, ``server.stop()`` ends it.
    """
    if not 0 <= port <= 65535:
        raise SpecificationError(f"port must be in 0..65535, got {port}")
    scene = load_scene(list(paths), rig=rig)
    server = ViewerServer(scene, host=host, port=port, out_dir=None if out_dir is None else Path(out_dir)).start()
    if open_browser:
        webbrowser.open(server.url)
    return server
