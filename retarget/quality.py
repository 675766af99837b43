"""Quality flags: the figures of a stage's report held against stated thresholds.

Every command prints the figures of its stage; a user with a few hundred clips needs to be told which
of them are out of bounds, not to read them all. A :class:`Check` reads one figure from a report and
its threshold (from the same report when the stage states its own, e.g. the fit's marker-error
thresholds); :func:`quality` runs a stage's checks and :func:`quality_line` says the result in one
line. A figure the stage could not measure (``None``: a transfer without foot contacts has no skating)
is listed as not measured, never passed or failed. ``retarget batch`` marks a clip whose checks are
not all within their thresholds ``suspect``, with these reasons.

The thresholds for the commands (no truth is known there) are the fit's own marker-error thresholds
(``IKOptions.rms_threshold``, 20 mm by default) and, for the rest, the levels at which a result is
visibly wrong in a preview: feet sliding or sinking by 5 mm, any joint-limit violation, keys over
their own tolerance, more than 5 % of the frames over the fit's thresholds.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

__all__ = ["CALIBRATION", "FIT", "KEYS", "TRANSFER", "Check", "quality", "quality_line"]

#: Over this share of frames (%) over the fit's marker-error thresholds, a fit is flagged.
FAILING_FRAMES_PERCENT = 5.0
#: Foot skating per contact phase and floor penetration (mm) at which a retargeted clip is flagged.
SKATING_MM = 5.0
PENETRATION_MM = 5.0
#: A calibration whose residual RMS (mm) is as large as a failing fit frame's is flagged.
CALIBRATION_RMS_MM = 20.0


@dataclass(frozen=True)
class Check:
    """One figure of a report held against a threshold.

    ``value(report)`` and ``limit(report)`` read the report (None: not measured); the check passes
    when value <= limit (``equal``: value == limit). ``on_fail`` is ``"fail"``, or ``"warn"`` for a
    figure that is explained elsewhere rather than a fault of the stage (the demo's frames that its
    synthetic artifacts make fail on purpose).
    """

    stage: str
    label: str
    unit: str
    value: Callable[[dict], float | None]
    limit: Callable[[dict], float]
    equal: bool = False
    on_fail: str = "fail"

    def verdict(self, report: dict) -> tuple[str, float | None, float]:
        """``("pass" | "warn" | "fail" | "not measured", value, limit)``."""
        try:
            value = self.value(report)
            limit = self.limit(report)
        except (KeyError, TypeError, ZeroDivisionError):
            return "not measured", None, float("nan")
        if value is None:
            return "not measured", None, limit
        ok = value == limit if self.equal else value <= limit
        return ("pass" if ok else self.on_fail), value, limit

    def describe(self, value: float, limit: float) -> str:
        """``"marker RMS, mean 35.2 mm > 20 mm"``."""
        unit = f" {self.unit}" if self.unit and self.unit != "%" else self.unit
        return f"{self.label} {_num(value)}{unit} {'≠' if self.equal else '>'} {_num(limit)}{unit}"


def _num(v: float) -> str:
    return f"{v:.0f}" if float(v).is_integer() else f"{v:.3g}"


def _failing_percent(r: dict) -> float:
    return 100.0 * len(r["failing_frames"]) / r["frames"]


#: The fit's report (:meth:`retarget.ik.IKResult.report`).
FIT: tuple[Check, ...] = (
    Check("fit", "marker RMS, mean", "mm", lambda r: r["summary"]["marker_rms_mm_mean"],
          lambda r: r["thresholds"]["rms_mm"]),
    Check("fit", "frames over the marker-error thresholds", "%", _failing_percent,
          lambda r: FAILING_FRAMES_PERCENT),
    Check("fit", "joint-limit violations", "", lambda r: r["limit_violations"], lambda r: 0, equal=True),
)
#: The transfer's report (:attr:`retarget.motion_transfer.TransferResult.report`).
TRANSFER: tuple[Check, ...] = (
    Check("transfer", "foot skating per contact phase", "mm", lambda r: r["foot_skating_mm"],
          lambda r: SKATING_MM),
    Check("transfer", "floor penetration", "mm", lambda r: r["floor_penetration_mm"], lambda r: PENETRATION_MM),
    Check("transfer", "joint-limit violations", "", lambda r: r["limit_violations"], lambda r: 0, equal=True),
)
#: The keyframe report (:meth:`retarget.keyframes.KeyframeResult.report`); 1 µm of rounding allowed.
KEYS: tuple[Check, ...] = (
    Check("keys", "largest joint error of the keys", "mm", lambda r: r["max_error_mm"],
          lambda r: r["tolerance_mm"] + 1e-3),
)
#: The calibration's report (:attr:`retarget.calibration.CalibrationResult.report`).
CALIBRATION: tuple[Check, ...] = (
    Check("calibration", "marker residual RMS", "mm", lambda r: r["residuals"]["rms_mm"],
          lambda r: CALIBRATION_RMS_MM),
)


def quality(report: dict, checks: Sequence[Check]) -> dict:
    """The checks on ``report`` as JSON: ``over_threshold`` (one entry per figure out of bounds:
    ``figure``, ``value``, ``threshold``, ``unit``, ``text``), ``within`` (labels) and ``not_measured``."""
    over, within, unmeasured = [], [], []
    for check in checks:
        verdict, value, limit = check.verdict(report)
        if verdict == "not measured":
            unmeasured.append(check.label)
        elif verdict == "pass":
            within.append(check.label)
        else:
            assert value is not None  # a measured verdict has a value
            over.append({"stage": check.stage, "figure": check.label, "value": value, "threshold": limit,
                         "unit": check.unit, "text": check.describe(value, limit)})
    return {"over_threshold": over, "within": within, "not_measured": unmeasured}


def quality_line(q: dict) -> str:
    """One line for a command's output: every figure over its threshold, or that all are within."""
    n = len(q["over_threshold"]) + len(q["within"])
    unmeasured = f"; not measured: {', '.join(q['not_measured'])}" if q["not_measured"] else ""
    if q["over_threshold"]:
        return "quality: OVER THRESHOLD: " + "; ".join(o["text"] for o in q["over_threshold"]) + unmeasured
    if n == 1:
        return f"quality: the 1 checked figure is within its threshold{unmeasured}"
    return f"quality: all {n} checked figures within their thresholds{unmeasured}"
