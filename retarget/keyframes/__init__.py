"""Keyframes under an error bound you choose.

- :mod:`~retarget.keyframes.extraction` — :func:`extract_keyframes` (greedy or optimal, pose or
  per-joint keys, keys forced at foot contacts), the uniform baseline, keyframe JSON files;
- :mod:`~retarget.keyframes.span_errors` — the measured points and the errors a span leaves;
- :mod:`~retarget.keyframes.search` — the greedy and optimal searches, every segment at once;
- :mod:`~retarget.keyframes.spline_search` — keys for the clamped C² spline Blender and three.js play;
- :mod:`~retarget.keyframes.channel_kinematics` — point positions from channels, batched (the inner loop).
"""

from retarget.keyframes.extraction import (
    INTERPOLATIONS,
    METHODS,
    KeyframeResult,
    UniformResult,
    extract_keyframes,
    load_keyframes_json,
    save_keyframes_json,
    uniform_baseline,
    uniform_frames,
    uniform_keyframes,
)
from retarget.keyframes.span_errors import (
    keyframe_errors,
    measurement_points,
    point_positions,
)

__all__ = [
    "INTERPOLATIONS",
    "METHODS",
    "KeyframeResult",
    "UniformResult",
    "extract_keyframes",
    "keyframe_errors",
    "load_keyframes_json",
    "measurement_points",
    "point_positions",
    "save_keyframes_json",
    "uniform_baseline",
    "uniform_frames",
    "uniform_keyframes",
]
