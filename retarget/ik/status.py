"""Per-frame status codes of the marker IK, shared by its back ends."""

__all__ = ["CONVERGED", "FAILED", "MAX_ITERATIONS", "STALLED", "STATUS_NAMES", "TOO_FEW_MARKERS"]

#: Per-frame status codes, in the order of their integer values.
STATUS_NAMES = ("converged", "max_iterations", "stalled", "too_few_markers", "failed")
CONVERGED, MAX_ITERATIONS, STALLED, TOO_FEW_MARKERS, FAILED = range(5)
