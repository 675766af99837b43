"""The main job, as stages used by both ``retarget demo`` and ``retarget batch``.

- :mod:`~retarget.pipeline.stages` — calibrate, fit, smooth, transfer, keys, render: one function each,
  and :func:`process_clip`, a batch clip's run through them;
- :mod:`~retarget.pipeline.resolve` — rig, marker-set, target, joint-map and size lookup;
- :mod:`~retarget.pipeline.batch` — the resumable batch runner (process pool or Dask);
- :mod:`~retarget.pipeline.demo` — the demo on a synthetic capture, its report in
  :mod:`~retarget.pipeline.demo_report`.
"""

from mocap.lazy_exports import lazy_getattr

#: public name -> module that defines it, imported on first use: a command that needs only
#: ``resolve`` (transfer, fit, keys) must not pay for the demo's synthesis (SciPy), the renderer or Dask
_EXPORTS = {
    "BatchSummary": "retarget.pipeline.batch",
    "ClipJob": "retarget.pipeline.batch",
    "discover_clips": "retarget.pipeline.batch",
    "run_batch": "retarget.pipeline.batch",
    "DemoOptions": "retarget.pipeline.demo",
    "run_demo": "retarget.pipeline.demo",
    "capture_rig": "retarget.pipeline.resolve",
    "load_template": "retarget.pipeline.resolve",
    "parse_size": "retarget.pipeline.resolve",
    "resolve_target": "retarget.pipeline.resolve",
    "LOWPASS_HZ": "retarget.pipeline.stages",
    "calibrate_subject": "retarget.pipeline.stages",
    "fit_capture": "retarget.pipeline.stages",
    "keys_for_motion": "retarget.pipeline.stages",
    "keys_for_transfer": "retarget.pipeline.stages",
    "process_clip": "retarget.pipeline.stages",
    "render_preview": "retarget.pipeline.stages",
    "smooth_fit": "retarget.pipeline.stages",
    "transfer_motion": "retarget.pipeline.stages",
    "write_json": "retarget.pipeline.stages",
}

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

__getattr__ = lazy_getattr(__name__, _EXPORTS, globals())


def __dir__() -> list[str]:
    return sorted(__all__)
