"""The viewer in a real headless browser (chromium + playwright, WebGL by SwiftShader).

Truth is computed here, independently of the page: joint positions by :mod:`mocap.kinematics` on the
``human`` rig the walk was made from, pixels by projecting them with the camera matrices the page
reports, and the drawn joint found in the screenshot (a magenta marker sphere the page draws on top).
"""

from __future__ import annotations

import time

import cv2
import numpy as np
import pytest
from scipy.optimize import least_squares

from mocap.io import load
from mocap.kinematics import joint_positions, point_jacobian
from retarget.viewer import serve

pytestmark = pytest.mark.slow

VIEWPORT = {"width": 960, "height": 640}


@pytest.fixture(scope="module")
def server(viewer_walk):
    srv = serve([viewer_walk["bvh"], viewer_walk["c3d"]], open_browser=False, out_dir=viewer_walk["folder"])
    yield srv
    srv.stop()


@pytest.fixture
def page(viewer_browser, server):
    pg = viewer_browser.new_page(viewport=VIEWPORT, device_scale_factor=1)
    errors: list[str] = []
    pg.on("pageerror", lambda e: errors.append(str(e)))
    pg.goto(server.url)
    pg.wait_for_function("window.viewer && window.viewer.ready", timeout=30000)
    yield pg
    assert not errors, errors
    if not pg.is_closed():
        pg.close()


def camera(pg) -> dict:
    c = pg.evaluate("window.viewer.cameraMatrices()")
    # three.js stores matrices column-major
    c["P"] = np.array(c["projection"]).reshape(4, 4).T
    c["V"] = np.array(c["view"]).reshape(4, 4).T
    return c


def project(c: dict, x: np.ndarray) -> np.ndarray:
    """Pixel (CSS px, page coordinates) of world point ``x (3,)``."""
    h = c["P"] @ c["V"] @ np.append(x, 1.0)
    ndc = h[:3] / h[3]
    return np.array([c["left"] + (ndc[0] + 1) / 2 * c["width"], c["top"] + (1 - ndc[1]) / 2 * c["height"]])


def screenshot(pg) -> np.ndarray:
    return cv2.imdecode(np.frombuffer(pg.screenshot(), np.uint8), cv2.IMREAD_COLOR)[..., ::-1]  # RGB


def magenta_centroid(img: np.ndarray) -> np.ndarray:
    r, g, b = (img[..., i].astype(int) for i in range(3))
    ys, xs = np.nonzero((r > 200) & (b > 200) & (g < 40))  # not the unknown-residual marker colour (g = 77)
    assert xs.size > 10, "the highlighted joint is not on screen"
    return np.array([xs.mean() + 0.5, ys.mean() + 0.5])


def idle(pg) -> None:
    pg.wait_for_function("!window.viewer.state.inflight && !window.viewer.state.queue.length", timeout=30000)


def reply_to(pg, action) -> dict:
    """Run ``action()`` (a click, a send) and return the next message the page receives."""
    n = pg.evaluate("window.viewer.state.received")
    action()
    pg.wait_for_function(f"window.viewer.state.received > {n}", timeout=30000)
    return pg.evaluate("window.viewer.state.lastMessage")


def set_frame(pg, k: int) -> None:
    pg.locator("#timeline").fill(str(k))
    pg.wait_for_function(f"window.viewer.frame() === {k}")


def test_canvas_shows_the_skeleton_where_fk_puts_it(page, viewer_walk):
    img = screenshot(page)
    body = img[60: VIEWPORT["height"] - 60].reshape(-1, 3).astype(int)  # between the HUD and the control bar
    colors, counts = np.unique(body, axis=0, return_counts=True)
    background = colors[counts.argmax()]
    drawn = np.abs(body - background).sum(1) > 60
    assert drawn.mean() > 0.003, f"blank canvas: {drawn.mean():.4%} of the pixels differ from the background"
    rig, motion = viewer_walk["rig"], viewer_walk["motion"]
    truth = joint_positions(rig.skeleton, motion.q)  # (F, J, 3) from the rig, not from the file
    hand = rig.skeleton.joint_index("wrist_r")
    page.evaluate(f"window.viewer.highlight(0, {hand})")
    errors = []
    for k in (0, 25, 50):  # scrubbing to frame k shows frame k
        set_frame(page, k)
        assert page.locator("#frameLabel").inner_text() == str(k)
        c = camera(page)
        errors.append(np.linalg.norm(magenta_centroid(screenshot(page)) - project(c, truth[k, hand])))
    assert max(errors) <= 2.0, f"drawn vs FK, px: {errors}"
    # the capture's markers are the rig's model markers: residuals ~0, shown green, RMS in the HUD
    assert "marker RMS 0.0 mm" in page.locator("#hud").inner_text()


def drag(pg, start: np.ndarray, end: np.ndarray, steps: int = 15) -> None:
    pg.mouse.move(*start)
    pg.mouse.down()
    for t in np.linspace(0, 1, steps + 1)[1:]:
        pg.mouse.move(*(start + t * (end - start)))
    pg.mouse.up()
    idle(pg)


def in_view_plane(c: dict, origin: np.ndarray, right: float, up: float) -> np.ndarray:
    """``origin`` moved ``right``/``up`` metres along the camera's screen axes."""
    R = c["V"][:3, :3]  # rows: camera x (right), y (up), z (back) in world coordinates
    return origin + right * R[0] + up * R[1]


def last_pose(pg) -> dict:
    return pg.evaluate("window.viewer.state.lastPose[0]")


def test_drag_right_hand_with_feet_pinned_then_key_save_undo(page, viewer_walk, server):
    rig, motion = viewer_walk["rig"], viewer_walk["motion"]
    sk = rig.skeleton
    k = 30
    set_frame(page, k)
    truth = joint_positions(sk, motion.q[k])
    hand = sk.joint_index("wrist_r")
    feet = [sk.joint_index(n) for n in ("ankle_l", "toe_l", "ankle_r", "toe_r")]
    c = camera(page)
    goal = in_view_plane(c, truth[hand], 0.12, 0.15)
    drag(page, project(c, truth[hand]), project(c, goal))
    pose = last_pose(page)
    target = np.array(page.evaluate("window.viewer.state.lastTarget"))
    # the target the page sent: on the drag plane through the hand, under the last mouse position
    normal = -c["V"][2, :3]
    assert abs(np.dot(target - truth[hand], normal)) < 1e-6
    assert np.linalg.norm(project(c, target) - project(c, goal)) <= 1.0
    q = np.array(pose["q"])
    x = joint_positions(sk, q)
    assert np.linalg.norm(x[hand] - target) <= 1e-3
    assert sk.limit_violations(q, tol=0.0) == 0
    assert np.linalg.norm(x[feet] - truth[feet], axis=-1).max() <= 1e-4
    assert np.linalg.norm(x[hand] - truth[hand]) > 0.1  # it really moved

    assert reply_to(page, lambda: page.click("#key"))["keys"] == [k]
    saved = {}
    for fmt in ("bvh", "glb"):
        page.select_option("#format", fmt)
        saved[fmt] = reply_to(page, lambda: page.click("#save"))
        assert saved[fmt]["type"] == "saved" and saved[fmt]["file"] == f"walk_edited.{fmt}"
        assert saved[fmt]["keys"] == [k]
    for fmt, info in saved.items():
        back = load(info["path"])
        idx = [back.skeleton.joint_index(n) for n in sk.joint_names]
        P = back.joint_positions()[:, idx]
        assert np.abs(P[k] - x).max() <= 1e-5, fmt  # the key is in the file
        assert np.abs(P[k + 5] - joint_positions(sk, motion.q[k + 5])).max() <= 1e-5, fmt  # others unchanged
    # the download link serves the saved file
    body = page.request.get(server.url + saved["bvh"]["url"]).body()
    assert body.startswith(b"HIERARCHY")

    for _ in range(2):  # undo the key, then the drag
        assert reply_to(page, lambda: page.click("#undo"))["undone"] is True
    shown = np.array(page.evaluate("window.viewer.shown(0)")).reshape(-1, 3)
    assert np.abs(shown - truth).max() <= 1e-5


def test_shift_click_pins_another_joint(page, viewer_walk):
    rig, motion = viewer_walk["rig"], viewer_walk["motion"]
    sk = rig.skeleton
    k = 15
    set_frame(page, k)
    truth = joint_positions(sk, motion.q[k])
    hand, other = sk.joint_index("wrist_r"), sk.joint_index("head")
    c = camera(page)
    page.keyboard.down("Shift")
    page.mouse.click(*project(c, truth[other]))
    page.keyboard.up("Shift")
    assert page.evaluate("[...window.viewer.state.actors[0].pins]") == [other]
    drag(page, project(c, truth[hand]), project(c, in_view_plane(c, truth[hand], -0.1, 0.1)))
    x = joint_positions(sk, np.array(last_pose(page)["q"]))
    target = np.array(page.evaluate("window.viewer.state.lastTarget"))
    assert np.linalg.norm(x[hand] - target) <= 1e-3
    feet = [sk.joint_index(n) for n in ("ankle_l", "toe_l", "ankle_r", "toe_r")]
    assert np.linalg.norm(x[[other, *feet]] - truth[[other, *feet]], axis=-1).max() <= 1e-4


def test_unreachable_target_ends_at_the_closest_point_and_stays(page, viewer_walk):
    rig, motion = viewer_walk["rig"], viewer_walk["motion"]
    sk = rig.skeleton
    k = 10
    set_frame(page, k)
    page.uncheck("#pinFeet")  # the arm and spine move, the body stays
    truth = joint_positions(sk, motion.q[k])
    hand = sk.joint_index("wrist_r")
    c = camera(page)
    goal = in_view_plane(c, truth[hand], 1.2, 1.0)
    drag(page, project(c, truth[hand]), project(c, goal))
    pose = last_pose(page)
    target = np.array(page.evaluate("window.viewer.state.lastTarget"))
    q = np.array(pose["q"])
    reached = np.linalg.norm(joint_positions(sk, q)[hand] - target)
    assert reached > 0.2  # out of reach indeed
    assert sk.limit_violations(q, tol=0.0) == 0
    # the closest point the same DOFs can reach, by an independent bounded solver from the frame's pose
    chain = set(sk.chain(hand)) - set(sk.roots)
    dofs = np.array([i for i in range(sk.n_dofs) if int(sk.dof_joint[i]) in chain])
    q0 = sk.clip_to_limits(motion.q[k])

    def residual(z: np.ndarray) -> np.ndarray:
        qq = q0.copy()
        qq[dofs] = z
        return joint_positions(sk, qq)[hand] - target

    def jacobian(z: np.ndarray) -> np.ndarray:
        qq = q0.copy()
        qq[dofs] = z
        return point_jacobian(sk, qq[None], np.array([hand]), np.zeros((1, 3)))[1][0, 0][:, dofs]

    best = least_squares(residual, q0[dofs], jac=jacobian, bounds=(sk.lower[dofs], sk.upper[dofs]))
    assert reached <= np.linalg.norm(best.fun) + 1e-3
    # stable: asking again for the same target changes nothing
    for phase in ("begin", "end"):
        msg = {"type": "drag", "phase": phase, "actor": 0, "frame": k, "joint": hand, "target": target.tolist(),
               "pins": []}
        reply = reply_to(page, lambda m=msg: page.evaluate("(m) => window.viewer.send(m)", m))
        assert reply["type"] == "pose"
        assert np.abs(np.array(reply["q"]) - q).max() <= 1e-6


def wait_sessions(server, n: int, timeout: float = 10.0) -> int:
    deadline = time.monotonic() + timeout
    while server.session_count != n and time.monotonic() < deadline:
        time.sleep(0.05)
    return server.session_count


def test_closing_the_tab_releases_its_session(viewer_browser, server):
    assert wait_sessions(server, 0) == 0  # the other tests' tabs are gone
    pg = viewer_browser.new_page(viewport=VIEWPORT)
    try:
        pg.goto(server.url)
        pg.wait_for_function("window.viewer && window.viewer.ready", timeout=30000)
        assert server.session_count == 1
    finally:
        pg.close()
    assert wait_sessions(server, 0) == 0


def test_two_files_side_by_side_and_overlaid(viewer_browser, viewer_walk):
    from mocap.io import save

    glb = viewer_walk["folder"] / "walk_copy.glb"
    save(viewer_walk["motion"], glb)
    srv = serve([viewer_walk["bvh"], glb], open_browser=False)
    try:
        pg = viewer_browser.new_page(viewport=VIEWPORT, device_scale_factor=1)
        pg.goto(srv.url)
        pg.wait_for_function("window.viewer && window.viewer.ready", timeout=30000)
        sk = viewer_walk["rig"].skeleton
        k = 40
        set_frame(pg, k)
        truth = joint_positions(sk, viewer_walk["motion"].q[k])
        second = srv.scene.actors[1].motion.skeleton  # the glTF's own joints (more nodes than the rig)
        hand = second.joint_index("wrist_r")
        pg.evaluate(f"window.viewer.highlight(1, {hand})")
        offset = np.array(pg.evaluate("window.viewer.offset(1)"))
        assert offset[1] < -0.5 and offset[0] == offset[2] == 0  # a lane of its own
        x = truth[sk.joint_index("wrist_r")]
        errors = [np.linalg.norm(magenta_centroid(screenshot(pg)) - project(camera(pg), x + offset))]
        pg.select_option("#layout", "overlay")
        assert pg.evaluate("window.viewer.offset(1)") == [0, 0, 0]
        pg.evaluate(f"window.viewer.highlight(1, {hand})")
        errors.append(np.linalg.norm(magenta_centroid(screenshot(pg)) - project(camera(pg), x)))
        assert max(errors) <= 2.0, errors
        pg.close()
    finally:
        srv.stop()


def test_markers_are_coloured_by_residual(viewer_browser, viewer_walk):
    from mocap.io import save
    from mocap.markers import Trajectories

    rig, motion = viewer_walk["rig"], viewer_walk["motion"]
    names = rig.markers.names
    measured = rig.markers.positions(motion.q)
    off = names.index("RFHD")
    measured[:, off, 2] += 0.05  # 5 cm above where the fit puts it: red (> 40 mm)
    path = viewer_walk["folder"] / "walk_off.c3d"
    save(Trajectories(names, measured, motion.rate), path)
    srv = serve([viewer_walk["bvh"], path], open_browser=False)
    try:
        pg = viewer_browser.new_page(viewport=VIEWPORT, device_scale_factor=1)
        pg.goto(srv.url)
        pg.wait_for_function("window.viewer && window.viewer.ready", timeout=30000)
        set_frame(pg, 20)
        c = camera(pg)
        img = screenshot(pg)
        colors = pg.evaluate("window.viewer.state.data.residual_colors")

        def color_at(x: np.ndarray) -> np.ndarray:
            u, v = np.round(project(c, x)).astype(int)
            return img[v - 1:v + 1, u - 1:u + 1].reshape(-1, 3).mean(0) / 255.0

        bad = color_at(measured[20, off])
        good = color_at(measured[20, names.index("LFHD")])
        assert np.abs(bad - colors["bad_color"]).max() < 0.1, bad
        assert np.abs(good - colors["ok"]).max() < 0.1, good
        pg.close()
    finally:
        srv.stop()
