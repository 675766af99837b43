"""report.html of ``retarget demo`` as people see it: Debian's Chromium (headless, Playwright) loads it
from 127.0.0.1, the embedded preview plays, and a full-page screenshot is kept as a test artefact.

Checked in the browser: the ``<video>`` in the page reaches ``readyState >= 2`` with the rendered width
and its ``currentTime`` advances; every image is embedded (``data:`` URIs: the page is one file, the
video beside it); the summary gives a verdict per stage; the visible text holds no raw field names
and no exponent notation.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from retarget.cli import main

pytestmark = [pytest.mark.slow, pytest.mark.gl]

WIDTH, HEIGHT = 320, 180

PLAY = """async () => {
  const v = document.querySelector('#preview video, video');
  if (!v) return {error: 'no video element'};
  if (v.readyState < 2) {
    const failed = await new Promise(done => {
      v.addEventListener('loadeddata', () => done(null));
      v.addEventListener('error', () => done(v.error ? (v.error.message || String(v.error.code)) : 'error'));
      v.querySelector('source')?.addEventListener('error', () => done('source error'));
      setTimeout(() => done('timeout, readyState ' + v.readyState), 15000);
      v.load();
    });
    if (failed) return {error: failed};
  }
  const out = {readyState: v.readyState, width: v.videoWidth, height: v.videoHeight,
               type: v.querySelector('source')?.type, attrs: {controls: v.controls, muted: v.muted,
               playsInline: v.playsInline}};
  await v.play();
  out.t0 = v.currentTime;
  await new Promise(r => setTimeout(r, 1200));
  out.t1 = v.currentTime;
  v.pause(); v.currentTime = 0;
  out.images = Array.from(document.images).map(i => ({src: i.src.slice(0, 22), w: i.naturalWidth,
                                                       shown: i.getBoundingClientRect().width}));
  out.text = document.body.innerText;
  out.badges = Array.from(document.querySelectorAll('#summary .badge')).map(b => b.textContent);
  return out;
}"""


@pytest.fixture(scope="module")
def demo_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("demo")
    assert main(["demo", "-o", str(out), "--seconds", "2", "--size", f"{WIDTH}x{HEIGHT}", "--quiet"]) == 0
    return out


def test_report_plays_its_preview_and_reads_well(chromium, web_server, demo_dir, tmp_path):
    base = web_server(demo_dir)
    page = chromium.new_page(viewport={"width": 1280, "height": 900})
    try:
        page.goto(f"{base}/report.html")
        result = page.evaluate(PLAY)
        shot = tmp_path / "report.png"
        page.screenshot(path=str(shot), full_page=True)
    finally:
        page.close()
    print(f"screenshot of report.html: {shot}")
    assert "error" not in result, f"Chromium could not play the report's video: {result.get('error')}"
    assert result["readyState"] >= 2
    assert (result["width"], result["height"]) == (WIDTH, HEIGHT)
    assert result["t1"] > result["t0"] + 0.3, f"currentTime did not advance: {result['t0']} -> {result['t1']}"
    assert result["type"] == "video/mp4" and all(result["attrs"].values()), result["attrs"]
    # one file: every image embedded, none scaled up from a thumbnail or left tiny
    assert result["images"] and all(i["src"].startswith("data:image/png") for i in result["images"])
    assert all(i["shown"] >= 600 for i in result["images"]), [i["shown"] for i in result["images"]]
    assert len(result["badges"]) == 5 and set(result["badges"]) <= {"pass", "warn", "fail"}, result["badges"]
    text = result["text"]
    assert "Summary" in text and "threshold" in text
    assert not re.search(r"\b[a-z]+_[a-z_]+_(mm|deg|s)\b", text), "a raw field name is shown"
    assert not re.search(r"\d[eE][+-]\d", text), "a number in exponent notation is shown"
    assert shot.stat().st_size > 50_000
