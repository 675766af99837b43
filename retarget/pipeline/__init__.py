"""The main job, as stages used by both ``retarget demo`` and ``retarget batch``.

- :mod:`~retarget.pipeline.stages` — calibrate, fit, smooth, transfer, keys, render: one function each,
  and :func:`process_clip`, a batch clip's run through them;
- :mod:`~retarget.pipeline.resolve` — rig, marker-set, target, joint-map and size lookup;
- :mod:`~retarget.pipeline.batch` — the resumable batch runner (process pool or Dask);
- :mod:`~retarget.pipeline.demo` — the demo on a synthetic capture, its report in
  :mod:`~retarget.pipeline.demo_report`.
"""

from retarget.pipeline.batch import BatchSummary, ClipJob, discover_clips, run_batch
from retarget.pipeline.demo import DemoOptions, run_demo
from retarget.pipeline.resolve import (
    capture_rig,
    load_template,
    parse_size,
    resolve_target,
)
from retarget.pipeline.stages import (
    LOWPASS_HZ,
    calibrate_subject,
    fit_capture,
    keys_for_motion,
    keys_for_transfer,
    process_clip,
    render_preview,
    smooth_fit,
    transfer_motion,
    write_json,
)

__all__ = [
    "LOWPASS_HZ",
    "BatchSummary",
    "ClipJob",
    "DemoOptions",
    "calibrate_subject",
    "capture_rig",
    "discover_clips",
    "fit_capture",
    "keys_for_motion",
    "keys_for_transfer",
    "load_template",
    "parse_size",
    "process_clip",
    "render_preview",
    "resolve_target",
    "run_batch",
    "run_demo",
    "smooth_fit",
    "transfer_motion",
    "write_json",
]
