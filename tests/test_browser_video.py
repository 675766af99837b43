"""The preview plays in a real browser: Debian's Chromium (headless, through Playwright) loads a page
served from 127.0.0.1 with a ``<video>`` of a preview rendered here.

Checked per format: ``readyState >= 2`` (HAVE_CURRENT_DATA), ``videoWidth``/``videoHeight`` as
rendered, ``currentTime`` advancing while it plays, and the first frame as the browser decodes it
(drawn into a canvas) matching the rendered RGB. Flat patches of the project's colours check the
colour conversion itself: Chromium honours the stream's matrix tag, and a BT.709 tag on this
BT.601 conversion moves them by up to 20 levels (measured), against 2 when right. The old
``mp4v`` output is the negative control: Chromium refuses it ("no supported streams"), which is
why it is only a fallback.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest

from render.video_format import VideoFormatWarning

pytestmark = [pytest.mark.slow, pytest.mark.gl]

WIDTH, HEIGHT = 640, 360  # from 640x360 up the writer encodes in its separate process

PROBE = """async (src) => {
  const v = document.createElement('video');
  v.muted = true; v.playsInline = true; v.preload = 'auto'; v.src = src;
  document.body.appendChild(v);
  const state = await new Promise(done => {
    v.addEventListener('error', () => done({error: v.error ? v.error.message || String(v.error.code) : 'error'}));
    v.addEventListener('loadeddata', () => done({}));
    setTimeout(() => done({error: 'timeout, readyState ' + v.readyState}), 15000);
  });
  if (state.error) return state;
  const out = {readyState: v.readyState, width: v.videoWidth, height: v.videoHeight, duration: v.duration};
  // the first frame, as decoded and colour-converted by the browser
  const c = document.createElement('canvas');
  c.width = v.videoWidth; c.height = v.videoHeight;
  const g = c.getContext('2d', {willReadFrequently: true});
  g.drawImage(v, 0, 0);
  out.png = c.toDataURL('image/png');  // lossless, and far quicker to hand over than a pixel list
  await v.play();
  const t0 = v.currentTime;
  await new Promise(r => setTimeout(r, 1200));
  out.t0 = t0; out.t1 = v.currentTime; out.paused = v.paused;
  return out;
}"""


def _patches() -> tuple[np.ndarray, list[tuple[int, int, int]]]:
    """A frame of flat vertical bands in the skeleton, residual and background colours."""
    from render.colors import SKELETON_COLORS

    colours = [tuple(round(255 * c) for c in rgb[:3]) for rgb in SKELETON_COLORS]
    colours += [(40, 180, 60), (230, 200, 40), (200, 40, 40), (238, 240, 245), (30, 30, 30)]
    frame = np.zeros((HEIGHT, WIDTH, 3), np.uint8)
    band = WIDTH // len(colours)
    for k, c in enumerate(colours):
        frame[:, k * band:(k + 1) * band] = c
    return frame, colours


PATCHES, PATCH_COLOURS = _patches()


@pytest.fixture(scope="module")
def previews(tmp_path_factory, gl_ctx):
    """The demo walk rendered by the project at 640x360 into H.264 MP4, VP9 WebM and (fallback) mp4v,
    and the RGB of its first frame."""
    from render.clip import ClipRenderer, ClipSpec, Panel, render_video
    from render.examples import demo_walk
    from render.video import write_video

    out = tmp_path_factory.mktemp("previews")
    d = demo_walk(60, 30.0, n_markers=20)
    panel = Panel("walk", d.world_T_joint, d.parents, d.markers, d.model_markers)
    with ClipRenderer([panel], ClipSpec(width=WIDTH, height=HEIGHT, fps=30.0, clip_name="browser test"),
                      rate=30.0) as clip:
        first = clip.render(0).copy()
        for name, codec in (("preview.mp4", None), ("preview.webm", None), ("old.mp4", "mp4v")):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", VideoFormatWarning)  # the mp4v control, on purpose
                assert render_video(clip, out / name, codec=codec) == 60
    for name in ("patches.mp4", "patches.webm"):
        write_video(out / name, [PATCHES] * 20, fps=20.0)
    (out / "index.html").write_text("<!doctype html><meta charset=utf-8><title>preview</title><body></body>")
    return out, first


def _decode_png(data_url: str) -> np.ndarray:
    import base64

    import cv2

    raw = base64.b64decode(data_url.split(",", 1)[1])
    return np.ascontiguousarray(cv2.imdecode(np.frombuffer(raw, np.uint8), cv2.IMREAD_COLOR)[..., ::-1])


def _play(chromium, base: str, name: str) -> dict:
    page = chromium.new_page()
    try:
        page.goto(f"{base}/index.html")
        return page.evaluate(PROBE, name)
    finally:
        page.close()


@pytest.mark.parametrize("name", ["preview.mp4", "preview.webm"])
def test_preview_plays_in_chromium(chromium, web_server, previews, name: str, tmp_path: Path):
    directory, first = previews
    result = _play(chromium, web_server(directory), name)
    assert "error" not in result, f"Chromium could not play {name}: {result.get('error')}"
    assert result["readyState"] >= 2
    assert (result["width"], result["height"]) == (WIDTH, HEIGHT)
    assert result["duration"] == pytest.approx(2.0, abs=0.05)
    assert result["t1"] > result["t0"] + 0.3, f"currentTime did not advance: {result['t0']} -> {result['t1']}"
    seen = _decode_png(result["png"])
    err = np.abs(seen.astype(int) - first.astype(int))
    # lossy coding and 4:2:0 chroma blur edges; a wrong matrix (BT.709 for BT.601) shifts every colour
    (tmp_path / f"{name}.json").write_text(json.dumps({"median": float(np.median(err)),
                                                       "p90": float(np.percentile(err, 90))}))
    assert np.median(err) <= 3 and np.percentile(err, 90) <= 10, (np.median(err), np.percentile(err, 90))
    # the light background in particular (the largest area): per-channel mean within 3 levels
    sky = (slice(0, HEIGHT // 6), slice(WIDTH // 3, 2 * WIDTH // 3))
    assert np.abs(seen[sky].reshape(-1, 3).mean(0) - first[sky].reshape(-1, 3).mean(0)).max() <= 3


def test_mp4v_is_refused_by_chromium(chromium, web_server, previews):
    """The negative control: the format the project wrote before does not play in a browser."""
    directory, _ = previews
    result = _play(chromium, web_server(directory), "old.mp4")
    assert "error" in result and "no supported streams" in result["error"].lower(), result.get("error")


@pytest.mark.parametrize("name", ["patches.mp4", "patches.webm"])
def test_colours_survive_the_browser(chromium, web_server, previews, name: str):
    directory, _ = previews
    result = _play(chromium, web_server(directory), name)
    assert "error" not in result, f"Chromium could not play {name}: {result.get('error')}"
    seen = _decode_png(result["png"])
    band = WIDTH // len(PATCH_COLOURS)
    for k, colour in enumerate(PATCH_COLOURS):
        centre = seen[HEIGHT // 2 - 20:HEIGHT // 2 + 20, k * band + band // 4:(k + 1) * band - band // 4]
        got = centre.reshape(-1, 3).mean(0)
        assert np.abs(got - colour).max() <= 4, f"band {k}: rendered {colour}, Chromium shows {got.round(1)}"
