"""The HUD text (no ghost glyphs), the residual strip, per-frame RMS from reports, and frame ranges."""

from __future__ import annotations

import numpy as np
import pytest

from render.adapters import report_rms, report_rms_threshold
from render.errors import RenderError
from render.hud import draw_text
from render.residual_strip import (
    StripBox,
    draw_residual_strip,
    strip_points,
    strip_scale,
)


def _distance_to(mask: np.ndarray) -> np.ndarray:
    """Distance in pixels from every pixel to the nearest True pixel of ``mask`` (OpenCV's exact L2)."""
    import cv2

    return cv2.distanceTransform((~mask).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)


@pytest.mark.parametrize("text", ["capture + fit", "retargeted: game", "frame 11/30   t = 0.33 s", "WMW iii"])
@pytest.mark.parametrize("scale", [0.45, 0.72, 1.3])
def test_outline_hugs_the_text(text: str, scale: float):
    """Light outline pixels lie within the outline width of the dark text: a thicker second copy of
    the string (the old way) ran past its end in OpenCV 5 and left light 'ghost' glyphs there."""
    img = np.full((120, 900, 3), 128, np.uint8)
    draw_text(img, [text], origin=(10, 10), scale=scale)
    dark = (img < 110).all(axis=-1)  # the strokes, antialiased edges included
    light = (img > 190).all(axis=-1)
    assert dark.any() and light.any()
    thick = max(1, round(scale * 1.6))
    grow = max(1, (thick + 1) // 2)
    assert _distance_to(dark)[light].max() <= grow + 2.5
    # and the text ends where getTextSize says: nothing drawn right of it
    import cv2

    (tw, _), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, thick)
    changed = (img != 128).any(axis=-1)
    assert np.flatnonzero(changed.any(axis=0)).max() <= 10 + tw + grow + thick + 1


def test_text_without_outline_and_clipping():
    img = np.full((40, 60, 3), 200, np.uint8)
    draw_text(img, ["a long line that runs off the image"], origin=(30, 20), outline=None)  # clipped, no error
    assert not (img > 210).any() and (img < 100).any()
    before = img.copy()
    draw_text(img, ["outside"], origin=(500, 500))
    assert np.array_equal(img, before)


def test_strip_geometry_is_linear():
    box = StripBox(10, 20, 101, 51)
    v = np.array([0.0, 5.0, 10.0, np.nan, 20.0])
    top = strip_scale(v)
    assert top == pytest.approx(23.0)
    pts = strip_points(v, box, top)
    assert np.allclose(pts[:, 0], [10, 35, 60, 85, 110])  # first frame at the left, last at the right edge
    assert pts[0, 1] == pytest.approx(70.0)  # 0 on the bottom row
    assert pts[4, 1] == pytest.approx(20 + 50 * (1 - 20 / 23))
    assert np.isnan(pts[3, 1])
    assert strip_scale(np.array([1.0, 2.0]), threshold=30.0) == pytest.approx(34.5)
    assert strip_scale(np.full(3, np.nan)) == 1.0


def test_strip_draws_curve_cursor_and_gap():
    img = np.full((100, 200, 3), 90, np.uint8)
    v = np.linspace(0.0, 0.02, 50)  # metres, rising
    v[20:25] = np.nan
    box = StripBox(20, 40, 160, 50)
    draw_residual_strip(img, v, 30, box, threshold=0.015)
    blue = (img[..., 2] > 150) & (img[..., 0] < 120)
    cols = np.flatnonzero(blue.any(axis=0))
    pts = strip_points(v * 1000, box, strip_scale(v * 1000, 15.0))
    gap = (int(pts[20, 0]) + 1, int(pts[24, 0]))
    assert not blue[:, gap[0]:gap[1]].any()  # no line across the NaN frames
    assert cols.min() <= 22 and cols.max() >= 177
    # the curve rises to the right: its lowest row (largest y) is at the left
    left, right = np.flatnonzero(blue[:, 25]), np.flatnonzero(blue[:, 170])
    assert left.mean() > right.mean()
    cursor = round(pts[30, 0])
    assert (img[40:90, cursor] < 60).all(axis=-1).sum() > 40  # a dark vertical line at the frame shown


def test_report_rms_reads_fit_and_calibration_reports():
    fit = {"frames": 3, "thresholds": {"rms_mm": 25.0}, "marker_rms_mm": [10.0, None, 12.5],
           "summary": {"marker_rms_mm_mean": 11.0}}
    assert np.allclose(report_rms(fit), [0.010, np.nan, 0.0125], equal_nan=True)
    assert report_rms_threshold(fit) == pytest.approx(0.025)
    calibration = {"residuals": {"per_frame_rms_mm": [1.0, 2.0]}}
    assert np.allclose(report_rms(calibration), [0.001, 0.002])
    demo = {"fit": {"marker_rms_mm": {"mean": 3.0, "max": 4.0}}}  # a summary object, not a list
    assert report_rms(demo) is None and report_rms_threshold(demo) is None


@pytest.mark.gl
def test_frame_range_and_rms_checks(gl):
    from render.clip import ClipRenderer, ClipSpec, Panel
    from render.examples import demo_walk

    d = demo_walk(121, 120.0, n_markers=6)
    with pytest.raises(ValueError, match="rms has 5 values, the panel 121 frames"):
        Panel("x", d.world_T_joint, d.parents, rms=np.zeros(5))
    panel = Panel("x", d.world_T_joint, d.parents, d.markers, rms=np.full(121, 0.01), rms_threshold=0.02)
    with ClipRenderer([panel], ClipSpec(width=64, height=48, fps=30.0), rate=120.0) as clip:
        assert clip.n_frames == 31
        r = clip.output_frames(40, 80)  # source 40..80 at 120 Hz = 0.333..0.667 s = output 10..20 at 30 fps
        assert r == range(10, 21)
        assert [clip.source_frame(i) for i in (r[0], r[-1])] == [40, 80]
        assert clip.output_frames() == range(31)
        with pytest.raises(RenderError, match="lasts less than one video frame"):
            clip.output_frames(41, 43)
        with pytest.raises(RenderError, match="source frames 0..120"):
            clip.output_frames(100, 121)
