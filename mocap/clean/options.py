"""What the cleaning stage may do, and its bounds: :class:`CleanOptions`."""

from __future__ import annotations

from dataclasses import asdict, dataclass

from mocap.errors import SpecificationError

__all__ = ["FILL_METHODS", "CleanOptions"]

#: The fill methods, in the order :func:`mocap.clean.clean_trajectories` tries them by default.
FILL_METHODS = ("spline", "rigid", "kinematic")


@dataclass(frozen=True)
class CleanOptions:
    """Settings of :func:`mocap.clean.clean_trajectories`. Lengths in metres, durations in seconds.

    Attributes
    ----------
    zeros : exact ``(0, 0, 0)`` samples are missing (Vicon writes gaps that way)
    frozen_frames : a run of at least this many bit-identical samples is a frozen marker (0: off)
    spikes : detect and remove single-sample outliers
    spike_threshold : a sample is a spike when its leave-one-out prediction error exceeds this many
        times the marker's own robust error scale (and ``spike_floor_m``)
    spike_floor_m : never call a deviation below this a spike (noise of a good studio is < 1 mm)
    swaps : detect and undo label swaps
    swap_distance_m : only pairs of markers that come this close somewhere are candidates
    swap_penalty : cost of one label switch, in squared robust z-scores (higher: fewer, surer swaps)
    fill : methods to use, in order of preference (:data:`FILL_METHODS`)
    spline_max_gap_s : longest gap the local polynomial spline bridges (0.1 s: 12 frames at 120 Hz)
    spline_context : measured samples used on each side of a gap
    rigid_max_gap_s, kinematic_max_gap_s : longest gaps for those fills (``None``: any length; they
        rebuild every frame from that frame's other markers or pose, so the error does not grow with length)
    rigid_min_markers : measured markers of the same segment needed in a frame for a rigid-body fill (≥ 3)
    rigid_reference_frames : the rigid shape is averaged over this many frames nearest the gap in
        which the marker and its donors are all measured
    rigidity_tolerance_m : without a marker set, markers whose mutual distances vary less than this
        (robust σ) form one rigid segment
    """

    zeros: bool = True
    frozen_frames: int = 10
    spikes: bool = True
    spike_threshold: float = 6.0
    spike_floor_m: float = 0.012
    swaps: bool = True
    swap_distance_m: float = 0.25
    swap_penalty: float = 12.0
    fill: tuple[str, ...] = FILL_METHODS
    spline_max_gap_s: float = 0.1
    spline_context: int = 4
    rigid_max_gap_s: float | None = None
    rigid_min_markers: int = 3
    rigid_reference_frames: int = 60
    kinematic_max_gap_s: float | None = None
    rigidity_tolerance_m: float = 0.004

    def __post_init__(self) -> None:
        def bad(name: str, why: str) -> SpecificationError:
            return SpecificationError(f"CleanOptions.{name}: {why}, got {getattr(self, name)!r}")

        unknown = [m for m in self.fill if m not in FILL_METHODS]
        if unknown:
            raise SpecificationError(f"CleanOptions.fill: unknown method(s) {', '.join(map(repr, unknown))}; "
                                     f"available: {', '.join(FILL_METHODS)}")
        object.__setattr__(self, "fill", tuple(self.fill))
        if not (isinstance(self.frozen_frames, int) and (self.frozen_frames == 0 or self.frozen_frames >= 2)):
            raise bad("frozen_frames", "must be 0 (off) or an int >= 2")
        for name in ("spike_threshold", "spike_floor_m", "swap_distance_m", "swap_penalty", "rigidity_tolerance_m"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and v > 0):
                raise bad(name, "must be a positive number")
        if not (self.spline_max_gap_s >= 0):
            raise bad("spline_max_gap_s", "must be >= 0")
        for name in ("rigid_max_gap_s", "kinematic_max_gap_s"):
            v = getattr(self, name)
            if v is not None and not (v >= 0):
                raise bad(name, "must be None (any length) or >= 0")
        if not (isinstance(self.spline_context, int) and self.spline_context >= 2):
            raise bad("spline_context", "must be an int >= 2")
        if not (isinstance(self.rigid_min_markers, int) and self.rigid_min_markers >= 3):
            raise bad("rigid_min_markers", "must be an int >= 3 (a rotation needs three points)")
        if not (isinstance(self.rigid_reference_frames, int) and self.rigid_reference_frames >= 1):
            raise bad("rigid_reference_frames", "must be an int >= 1")

    def to_dict(self) -> dict:
        d = asdict(self)
        d["fill"] = list(self.fill)
        return d
