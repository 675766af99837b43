"""What a synthetic capture should be: motion, subject, capture artifacts and the optical studio.

Frozen dataclasses validated on construction (a bad value raises :class:`SpecificationError` naming
the field, the value and what is allowed). Every artifact defaults to *off*, so ``CaptureSpec()`` is
a clean capture of the standard subject walking. :meth:`ArtifactSpec.realistic` is the studio preset.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from typing import Any

from mocap.errors import SpecificationError
from mocap.rigs import Rig
from mocap.synth.motion_names import DEFAULT_SECONDS, MOTION_HELP, MOTION_NAMES

__all__ = [
    "DEFAULT_SECONDS",
    "MOTION_HELP",
    "MOTION_NAMES",
    "ArtifactSpec",
    "CaptureSpec",
    "MotionSpec",
    "OpticalSpec",
    "SubjectSpec",
]

def _check(cond: bool, where: str, message: str) -> None:
    if not cond:
        raise SpecificationError(f"{where}: {message}")


def _finite(v: float) -> bool:
    return isinstance(v, (int, float)) and math.isfinite(v)


@dataclass(frozen=True)
class MotionSpec:
    """The procedural motion.

    name : one of :data:`MOTION_NAMES`
    seconds : duration; ``None`` takes the motion's natural length (walk 6 s, run 5 s, jump 4 s,
        squat 8 s, reach 8 s, tpose/apose 3 s, rom its whole sequence ≈ 60 s / speed). ``rom`` is
        time-scaled to fit an explicit duration.
    rate : frames per second
    speed : tempo factor, 1 = typical (walk 1.25 m/s, run 3.0 m/s for the standard subject; other
        motions play faster or slower)
    """

    name: str = "walk"
    seconds: float | None = None
    rate: float = 120.0
    speed: float = 1.0

    def __post_init__(self) -> None:
        w = "MotionSpec"
        _check(self.name in MOTION_NAMES, w, f"unknown motion {self.name!r}; available: {', '.join(MOTION_NAMES)}")
        _check(self.seconds is None or (_finite(self.seconds) and 0.1 <= self.seconds <= 600.0), w,
               f"seconds must be in [0.1, 600], got {self.seconds!r}")
        _check(_finite(self.rate) and 10.0 <= self.rate <= 2000.0, w,
               f"rate must be in [10, 2000] Hz, got {self.rate!r}")
        _check(_finite(self.speed) and 0.5 <= self.speed <= 1.6, w, f"speed must be in [0.5, 1.6], got {self.speed!r}")


@dataclass(frozen=True)
class SubjectSpec:
    """How to draw the subject from a base rig.

    rig : a built-in rig name or a rig ``.json`` path with the ``human`` rig's joints, DOFs and sites
    height_scale : overall size factor (1 = the rig as stored)
    segment_scale : each segment's length is scaled by a factor drawn uniformly in ``[1 − s, 1 + s]``
        (on top of ``height_scale``); markers and sites on a segment scale with it
    symmetric : left and right segments share their factor
    misplace_m : each marker's true offset moves by up to this many metres along the skin
        (uniform in a disc tangent to the body surface)
    """

    rig: str = "human"
    height_scale: float = 1.0
    segment_scale: float = 0.0
    symmetric: bool = True
    misplace_m: float = 0.0

    def __post_init__(self) -> None:
        w = "SubjectSpec"
        _check(_finite(self.height_scale) and 0.6 <= self.height_scale <= 1.4, w,
               f"height_scale must be in [0.6, 1.4], got {self.height_scale!r}")
        _check(_finite(self.segment_scale) and 0.0 <= self.segment_scale <= 0.3, w,
               f"segment_scale must be in [0, 0.3], got {self.segment_scale!r}")
        _check(_finite(self.misplace_m) and 0.0 <= self.misplace_m <= 0.08, w,
               f"misplace_m must be in [0, 0.08] m, got {self.misplace_m!r}")


@dataclass(frozen=True)
class ArtifactSpec:
    """Capture artifacts, each off by default; every one is recorded in the truth.

    noise_mm : σ of isotropic Gaussian noise added to every coordinate of every sample
    gap_fraction : fraction of all samples (frames × markers) to drop, as gaps whose lengths are
        log-normal with median ``gap_frames_median``; ``long_gap_share`` of the dropped samples
        come as long stretches of ``long_gap_seconds`` on a few markers
    swaps : number of label swaps between two nearby markers, each lasting a random span in
        ``swap_frames`` (inclusive) frames
    spikes : number of single-frame outliers of ``spike_cm`` (range, cm) in a random direction
    soft_tissue_mm : typical amplitude of the soft-tissue wobble of markers relative to the bone
        on soft segments (thigh, upper arm); stiffer segments move less
    """

    noise_mm: float = 0.0
    gap_fraction: float = 0.0
    gap_frames_median: float = 8.0
    long_gap_share: float = 0.3
    long_gap_seconds: tuple[float, float] = (0.5, 2.0)
    swaps: int = 0
    swap_frames: tuple[int, int] = (6, 60)
    swap_distance_m: float = 0.15
    spikes: int = 0
    spike_cm: tuple[float, float] = (3.0, 10.0)
    soft_tissue_mm: float = 0.0

    def __post_init__(self) -> None:
        w = "ArtifactSpec"
        _check(_finite(self.noise_mm) and 0.0 <= self.noise_mm <= 50.0, w,
               f"noise_mm must be in [0, 50], got {self.noise_mm!r}")
        _check(_finite(self.gap_fraction) and 0.0 <= self.gap_fraction <= 0.5, w,
               f"gap_fraction must be in [0, 0.5], got {self.gap_fraction!r}")
        _check(_finite(self.gap_frames_median) and self.gap_frames_median >= 1.0, w, "gap_frames_median must be >= 1")
        _check(_finite(self.long_gap_share) and 0.0 <= self.long_gap_share <= 1.0, w,
               "long_gap_share must be in [0, 1]")
        lo, hi = self.long_gap_seconds
        _check(0.0 < lo <= hi, w, f"long_gap_seconds must be 0 < lo <= hi, got {self.long_gap_seconds!r}")
        _check(isinstance(self.swaps, int) and 0 <= self.swaps <= 1000, w,
               f"swaps must be an int in [0, 1000], got {self.swaps!r}")
        a, b = self.swap_frames
        _check(isinstance(a, int) and isinstance(b, int) and 1 <= a <= b, w,
               f"swap_frames must be ints 1 <= a <= b, got {self.swap_frames!r}")
        _check(_finite(self.swap_distance_m) and self.swap_distance_m > 0, w, "swap_distance_m must be positive")
        _check(isinstance(self.spikes, int) and 0 <= self.spikes <= 100000, w,
               f"spikes must be an int >= 0, got {self.spikes!r}")
        lo, hi = self.spike_cm
        _check(0.0 < lo <= hi, w, f"spike_cm must be 0 < lo <= hi, got {self.spike_cm!r}")
        _check(_finite(self.soft_tissue_mm) and 0.0 <= self.soft_tissue_mm <= 30.0, w,
               f"soft_tissue_mm must be in [0, 30], got {self.soft_tissue_mm!r}")
        object.__setattr__(self, "long_gap_seconds", (float(self.long_gap_seconds[0]), float(self.long_gap_seconds[1])))
        object.__setattr__(self, "spike_cm", (float(self.spike_cm[0]), float(self.spike_cm[1])))
        object.__setattr__(self, "swap_frames", (int(a), int(b)))

    @classmethod
    def realistic(cls, **overrides: Any) -> ArtifactSpec:
        """A plausible studio mix: 0.7 mm noise, 2 % gaps, 2 swaps, 4 spikes, 3 mm soft tissue."""
        base: dict[str, Any] = {"noise_mm": 0.7, "gap_fraction": 0.02, "swaps": 2, "spikes": 4, "soft_tissue_mm": 3.0}
        base.update(overrides)
        return cls(**base)

    @property
    def any(self) -> bool:
        return bool(self.noise_mm or self.gap_fraction or self.swaps or self.spikes or self.soft_tissue_mm)


@dataclass(frozen=True)
class OpticalSpec:
    """A virtual optical studio; ``cameras = 0`` turns it off (markers are measured directly).

    cameras : number of cameras on a ring around the capture volume (≥ 2 when on)
    pixel_noise_px : σ of Gaussian noise on each image coordinate
    image_size : (width, height) pixels
    fov_deg : horizontal field of view
    distortion : OpenCV ``(k1, k2, p1, p2, k3)``; each camera's coefficients are jittered ±20 %
    ring_margin_m : distance of the camera ring beyond the extent of the motion
    mount_heights_m : camera heights alternate between these two values
    min_cameras : a marker is reconstructed when at least this many cameras see it
    occlusion : hide markers behind the body (capsules around the bones)
    """

    cameras: int = 0
    pixel_noise_px: float = 0.0
    image_size: tuple[int, int] = (2048, 2048)
    fov_deg: float = 60.0
    distortion: tuple[float, float, float, float, float] = (-0.12, 0.04, 0.0005, -0.0005, 0.0)
    ring_margin_m: float = 2.5
    mount_heights_m: tuple[float, float] = (2.4, 3.2)
    min_cameras: int = 2
    occlusion: bool = True

    def __post_init__(self) -> None:
        w = "OpticalSpec"
        _check(isinstance(self.cameras, int) and (self.cameras == 0 or 2 <= self.cameras <= 64), w,
               f"cameras must be 0 (off) or 2..64, got {self.cameras!r}")
        _check(_finite(self.pixel_noise_px) and 0.0 <= self.pixel_noise_px <= 20.0, w,
               f"pixel_noise_px must be in [0, 20], got {self.pixel_noise_px!r}")
        wd, ht = self.image_size
        _check(isinstance(wd, int) and isinstance(ht, int) and wd >= 64 and ht >= 64, w,
               f"image_size must be ints >= 64, got {self.image_size!r}")
        _check(_finite(self.fov_deg) and 10.0 <= self.fov_deg <= 120.0, w,
               f"fov_deg must be in [10, 120], got {self.fov_deg!r}")
        _check(len(self.distortion) == 5 and all(_finite(d) for d in self.distortion), w,
               "distortion must be 5 finite numbers")
        _check(_finite(self.ring_margin_m) and self.ring_margin_m > 0.5, w, "ring_margin_m must be > 0.5")
        _check(len(self.mount_heights_m) == 2 and all(_finite(h) and h > 0.5 for h in self.mount_heights_m), w,
               "mount_heights_m must be two heights > 0.5 m")
        _check(isinstance(self.min_cameras, int) and self.min_cameras >= 2, w, "min_cameras must be an int >= 2")
        object.__setattr__(self, "distortion", tuple(float(d) for d in self.distortion))
        object.__setattr__(self, "image_size", (int(wd), int(ht)))
        object.__setattr__(self, "mount_heights_m", tuple(float(h) for h in self.mount_heights_m))

    @property
    def enabled(self) -> bool:
        return self.cameras > 0


@dataclass(frozen=True, eq=False)
class CaptureSpec:
    """Everything :func:`mocap.synth.synthesize` needs besides the random generator.

    subject : a :class:`SubjectSpec` to draw a subject, or a :class:`mocap.rigs.Rig` (for example a
        subject written by ``--subject-out`` or by skeleton fitting) to capture that exact subject
    """

    motion: MotionSpec = field(default_factory=MotionSpec)
    subject: SubjectSpec | Rig = field(default_factory=SubjectSpec)
    artifacts: ArtifactSpec = field(default_factory=ArtifactSpec)
    optical: OpticalSpec = field(default_factory=OpticalSpec)

    def __post_init__(self) -> None:
        for name, kind in (("motion", MotionSpec), ("artifacts", ArtifactSpec), ("optical", OpticalSpec)):
            if not isinstance(getattr(self, name), kind):
                raise SpecificationError(f"CaptureSpec: {name} must be a {kind.__name__}, "
                                         f"got {type(getattr(self, name)).__name__}")
        if not isinstance(self.subject, (SubjectSpec, Rig)):
            raise SpecificationError("CaptureSpec: subject must be a SubjectSpec or a Rig, "
                                     f"got {type(self.subject).__name__}")

    def replace(self, **changes: Any) -> CaptureSpec:
        return replace(self, **changes)

    def to_dict(self) -> dict:
        """A JSON-able record of the spec (a given subject is recorded by name and marker count)."""
        subject = (asdict(self.subject) if isinstance(self.subject, SubjectSpec)
                   else {"given": self.subject.skeleton.name, "markers": self.subject.markers.n_markers})
        return {"motion": asdict(self.motion), "subject": subject, "artifacts": asdict(self.artifacts),
                "optical": asdict(self.optical)}
