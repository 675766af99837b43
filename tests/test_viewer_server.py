"""The viewer's server over real HTTP and WebSocket connections (aiohttp's client): token, files, abuse."""

from __future__ import annotations

import asyncio
import json
import random
from concurrent.futures import ThreadPoolExecutor

import aiohttp
import pytest

from retarget.viewer import ViewerError, serve
from retarget.viewer.protocol import MAX_MESSAGE_CHARS


@pytest.fixture(scope="module")
def server(viewer_walk):
    try:
        srv = serve([viewer_walk["bvh"], viewer_walk["c3d"]], open_browser=False, out_dir=viewer_walk["folder"])
    except ViewerError as exc:
        pytest.skip(f"the viewer cannot start here: {exc}")
    yield srv
    srv.stop()


def run(coro):
    """Run ``coro`` on a fresh event loop in its own thread (playwright's sync API, used by the browser
    tests in the same session, leaves a loop marked running on the main thread)."""
    with ThreadPoolExecutor(1) as pool:
        return pool.submit(asyncio.run, coro).result()


async def _status(url: str, **kw) -> tuple[int, bytes]:
    async with aiohttp.ClientSession() as s, s.get(url, **kw) as r:
        return r.status, await r.read()


def test_binds_localhost_and_prints_the_token(server):
    assert server.url.startswith("http://127.0.0.1:")
    assert server.token in server.url and len(server.token) >= 32


def test_requests_without_the_token_are_refused(server):
    base = f"http://127.0.0.1:{server.port}"
    t = server.token
    for path in ("/", "/scene.json", "/static/viewer.js", "/ws", f"/{t[:-1]}/", f"/{t}x/scene.json",
                 f"/x/{t}/scene.json", "/files/0", f"/{t.upper()}/"):
        status, body = run(_status(base + path))
        assert status == 403, path
        assert b"token" in body
    assert run(_status(server.url + "scene.json"))[0] == 200
    assert run(_status(server.url))[0] == 200


def test_websocket_without_the_token_is_refused(server):
    async def go(url: str) -> int:
        async with aiohttp.ClientSession() as s:
            try:
                async with s.ws_connect(url):
                    return 101
            except aiohttp.WSServerHandshakeError as exc:
                return exc.status

    assert run(go(f"ws://127.0.0.1:{server.port}/ws")) == 403
    assert run(go(f"ws://127.0.0.1:{server.port}/{server.token[::-1]}/ws")) == 403


def test_foreign_host_or_origin_is_refused(server):
    # DNS rebinding: a page of evil.example resolving to 127.0.0.1 sends its own Host / Origin
    assert run(_status(server.url + "scene.json", headers={"Host": "evil.example"}))[0] == 403
    assert run(_status(server.url + "scene.json", headers={"Origin": "http://evil.example"}))[0] == 403


def test_serves_only_the_given_files_and_its_assets(server, viewer_walk):
    status, body = run(_status(server.url + "files/0"))
    assert status == 200 and body == viewer_walk["bvh"].read_bytes()
    assert run(_status(server.url + "files/1"))[1] == viewer_walk["c3d"].read_bytes()
    for path in ("files/2", "files/-1", "files/x", "static/../../conftest.py", "static/%2e%2e%2fserver.py",
                 "static/server.py", "saved/walk.bvh", "saved/..%2fwalk.bvh", "../etc/passwd"):
        assert run(_status(server.url + path))[0] in (403, 404), path
    assert run(_status(server.url + "static/three.module.js"))[0] == 200
    scene = json.loads(run(_status(server.url + "scene.json"))[1])
    assert [a["name"] for a in scene["actors"]] == ["walk"]
    assert scene["actors"][0]["editable"] and scene["actors"][0]["markers"]["names"]


def _malformed(rng: random.Random, joints: int) -> str | bytes:
    """One of many kinds of bad message."""
    good = {"type": "drag", "phase": "begin", "actor": 0, "frame": 3, "joint": 5, "target": [0.1, 0.2, 1.0],
            "pins": []}
    kind = rng.randrange(14)
    if kind == 0:
        return bytes(rng.randrange(256) for _ in range(rng.randrange(1, 200)))
    if kind == 1:
        return json.dumps(good)[: rng.randrange(1, 60)]  # truncated JSON
    if kind == 2:
        return "[" * 100000  # deep nesting, too long
    if kind == 3:
        return "x" * (MAX_MESSAGE_CHARS + 1)
    if kind == 4:
        return json.dumps([good])
    if kind == 5:
        return json.dumps({**good, "type": rng.choice(["", "Drag", "exec", None, 3])})
    if kind == 6:
        return json.dumps({**good, "target": rng.choice([[1, 2], [1, 2, "3"], None, "up", [1e308 * 10, 0, 0]])})
    if kind == 7:
        return json.dumps(good).replace("1.0", rng.choice(["NaN", "Infinity", "-Infinity"]))
    if kind == 8:
        return json.dumps({**good, "actor": rng.choice([-1, 7, 10**9, "0", 0.5, True])})
    if kind == 9:
        return json.dumps({**good, "frame": rng.choice([-1, 61, 10**7, None])})
    if kind == 10:
        return json.dumps({**good, "joint": rng.choice([-3, joints, joints + 1000, 2.5])})
    if kind == 11:
        return json.dumps({**good, "phase": "move"})  # a move without a begin in this session
    if kind == 12:
        return json.dumps({"type": "save", "actor": 0, "format": rng.choice(["exe", "../x", "", None])})
    return json.dumps({"type": "key", "actor": 0, "frame": 0, "blend": rng.choice([-1, 10**6, "2"])})


def test_a_thousand_malformed_messages_leave_the_server_serving(server):
    joints = len(server.scene.actors[0].motion.skeleton.joint_names)

    async def go() -> tuple[int, dict, dict]:
        rng = random.Random(7)
        errors = 0
        async with aiohttp.ClientSession() as s, s.ws_connect(server.url.replace("http", "ws") + "ws",
                                                               max_msg_size=0) as ws:
            for _ in range(1000):
                msg = _malformed(rng, joints)
                await (ws.send_bytes(msg) if isinstance(msg, bytes) else ws.send_str(msg))
                reply = await ws.receive_json(timeout=30)
                errors += reply["type"] == "error"
            await ws.send_str(json.dumps({"type": "ping"}))
            pong = await ws.receive_json(timeout=30)
            await ws.send_str(json.dumps({"type": "drag", "phase": "begin", "actor": 0, "frame": 3, "joint": 5,
                                          "target": [0.1, 0.0, 1.2], "pins": [18, 19], "id": 1}))
            pose = await ws.receive_json(timeout=30)
        return errors, pong, pose

    errors, pong, pose = run(go())
    assert errors == 1000
    assert pong["type"] == "pong"
    assert pose["type"] == "pose" and pose["id"] == 1 and pose["violations"] == 0
    assert run(_status(server.url + "scene.json"))[0] == 200
    assert server.session_count == 0


def test_an_oversized_frame_closes_only_that_connection(server):
    # above 16 x the message limit aiohttp drops the connection (code 1009) without reading it all
    async def go() -> tuple[bool, bool]:
        async with aiohttp.ClientSession() as s:
            async with s.ws_connect(server.url.replace("http", "ws") + "ws", max_msg_size=0) as ws:
                try:
                    await ws.send_str("y" * (64 * MAX_MESSAGE_CHARS))
                    closed = (await ws.receive(timeout=30)).type in (aiohttp.WSMsgType.CLOSE,
                                                                    aiohttp.WSMsgType.CLOSED)
                except ConnectionError:
                    closed = True
            async with s.ws_connect(server.url.replace("http", "ws") + "ws") as ws:
                await ws.send_str('{"type": "ping"}')
                return closed, (await ws.receive_json(timeout=30))["type"] == "pong"

    closed, ok = run(go())
    assert closed and ok


def test_port_in_use_is_a_clear_error(server, viewer_walk):
    with pytest.raises(ViewerError, match="cannot serve"):
        serve([viewer_walk["bvh"]], port=server.port, open_browser=False)


def test_notebook_iframe_of_an_in_memory_fit(viewer_walk, tmp_path):
    pytest.importorskip("IPython", reason="IPython comes with the dev extra (ipykernel)")
    from retarget.viewer import show, stop_all

    frame = show([viewer_walk["motion"]], height=400, out_dir=tmp_path)
    try:
        html = frame._repr_html_()
        assert frame.src in html and 'height="400"' in html
        assert frame.src.startswith("http://127.0.0.1:") and frame.server.token in frame.src
        assert run(_status(frame.src))[0] == 200
        scene = json.loads(run(_status(frame.src + "scene.json"))[1])
        assert scene["actors"][0]["name"] == "motion1" and scene["actors"][0]["editable"]
        assert run(_status(frame.src + "files/0"))[0] == 404  # nothing on disk was given
    finally:
        assert stop_all() == 1


def test_cli_prints_the_url_serves_and_stops_on_ctrl_c(viewer_walk):
    import signal
    import subprocess
    import sys

    script = ("import argparse, sys\n"
              "from retarget.cli import view as cli\n"
              "p = argparse.ArgumentParser(); cli.add_arguments(p)\n"
              "sys.exit(cli.run(p.parse_args(sys.argv[1:])))\n")
    proc = subprocess.Popen([sys.executable, "-c", script, str(viewer_walk["bvh"]), "--no-browser"],
                            stdout=subprocess.PIPE, text=True)
    try:
        url = None
        for line in proc.stdout:
            if line.startswith("viewer at "):
                url = line.split()[2]
                break
        assert url is not None and url.startswith("http://127.0.0.1:")
        assert run(_status(url))[0] == 200
        assert run(_status(url.rsplit("/", 2)[0] + "/"))[0] == 403
    finally:
        proc.send_signal(signal.SIGINT)
        code = proc.wait(30)
        proc.stdout.close()
    assert code == 0


def test_stop_closes_open_tabs_promptly(viewer_walk):
    import time

    srv = serve([viewer_walk["bvh"]], open_browser=False)

    async def go() -> tuple[float, object]:
        async with aiohttp.ClientSession() as s, s.ws_connect(srv.url.replace("http", "ws") + "ws") as ws:
            await ws.send_str('{"type": "ping"}')
            await ws.receive_json(timeout=30)
            t0 = time.monotonic()
            await asyncio.get_running_loop().run_in_executor(None, srv.stop)
            msg = await ws.receive(timeout=10)
            return time.monotonic() - t0, msg.type

    seconds, kind = run(go())
    assert seconds < 10 and kind in (aiohttp.WSMsgType.CLOSE, aiohttp.WSMsgType.CLOSED)
    assert srv.wait(0) and srv.session_count == 0


def test_cli_module_has_what_a_retarget_subcommand_needs():
    import argparse

    from retarget.cli import view as cli

    assert cli.NAME == "view" and cli.HELP and "example" in cli.DESCRIPTION
    parser = argparse.ArgumentParser()
    cli.add_arguments(parser)
    args = parser.parse_args(["a.bvh", "b.c3d", "--port", "8765", "--no-browser"])
    assert args.files == ["a.bvh", "b.c3d"] and args.port == 8765 and args.no_browser and args.host == "127.0.0.1"
