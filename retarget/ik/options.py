"""Settings of the marker IK (:class:`IKOptions`) and its solver back ends."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

from mocap.errors import SpecificationError
from retarget.ik.symbolic import LOSSES

__all__ = ["METHODS", "IKOptions"]

#: Solver back ends (see :mod:`retarget.ik.solver`).
METHODS = ("lm", "ipopt", "sqp")


@dataclass(frozen=True)
class IKOptions:
    """Settings of :class:`MarkerIK`. Lengths in metres, angles in radians.

    Attributes
    ----------
    method : ``"lm"``, ``"ipopt"`` or ``"sqp"``
    loss : ``"squared"``, ``"huber"`` or ``"cauchy"``; ``robust_scale`` is the Huber/Cauchy δ (m)
    damping : λ in m² per rad² (per m² for translation DOFs), or None (default) for automatic:
        ``λ = damping_gain · σ̂²`` with σ̂ the capture's noise, estimated from the markers
        (:func:`retarget.metrics.marker_noise_sigma`), kept within ``[min_damping, max_damping]``.
        It is the MAP weight of a prior on the frame-to-frame change of each joint (about 3.6° per
        frame for the default gain 250 rad⁻²): a clean capture is fitted without lag, a noisy one is
        steadied where its markers say little (σ = 2 mm gives λ = 1e-3). Scaling λ with the frame
        rate (the prior per second rather than per frame) was tried and measured worse below 120 Hz
        on ``mocap.synth`` walks (1.30° vs 1.10° at 30 Hz, σ = 2 mm), better only at 240 Hz (0.72° vs
        0.82°), so it is not done. 0 switches the damping off.
    damping_gain, min_damping, max_damping : see ``damping``; the floor keeps DOFs that no marker
        sees where they were
    max_iterations : per frame
    step_tolerance : stop when an accepted step changes no DOF by more than this (rad or m)
    rel_tolerance, abs_tolerance : stop when the cost can fall by less than
        ``max(rel_tolerance · cost, abs_tolerance · Σw)`` — the Gauss–Newton model predicts no more, or
        an accepted step achieved no more. With the defaults (1e-5, 1e-12 m²) a fit at the noise floor
        stops within a few per cent of its own statistical uncertainty, and a noise-free
        fit goes on to a marker RMS near a micrometre.
    passes : 2 (default) solves forward and backward in time, each pass damped towards the
        neighbouring frame it came from, and averages the two: each pass lags the motion by about
        ``λ/(JᵀJ + λ)`` of a frame's change, in opposite directions, so the average has no lag (like
        ``filtfilt``) and less noise; the damping ramps up over the first and last 10 frames, where
        one of the passes has only just started. Where the passes disagree by more than 0.2 (rad or m)
        the better-fitting one is kept. 1 is a single causal pass (for streaming).
    min_markers : frames with fewer usable markers keep the previous pose (status ``too_few_markers``)
    reinit_gap : after this many consecutive frames without 3 root-segment markers, the next frame
        starts again from the rigid fit of the root
    rms_threshold, max_threshold : a frame whose marker RMS or largest marker error exceeds these is
        reported as failing (OpenSim's guidance: 2 cm and 4 cm)
    compile : True (require gcc), False (CasADi virtual machine), None (compile when possible)
    cache_dir : where compiled libraries are kept (default :func:`retarget.ik.codegen.cache_dir`)
    nlp_options : extra options for ``casadi.nlpsol`` (``"ipopt"``/``"sqp"`` only), merged last
    """

    method: str = "lm"
    loss: str = "squared"
    robust_scale: float = 0.01
    damping: float | None = None
    damping_gain: float = 250.0
    min_damping: float = 1e-7
    max_damping: float = 1e-2
    max_iterations: int = 50
    step_tolerance: float = 1e-7
    rel_tolerance: float = 1e-5
    abs_tolerance: float = 1e-12
    min_markers: int = 3
    reinit_gap: int = 12
    rms_threshold: float = 0.02
    max_threshold: float = 0.04
    compile: bool | None = None
    cache_dir: str | None = None
    nlp_options: Mapping = field(default_factory=dict)
    passes: int = 2

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise SpecificationError(f"unknown IK method {self.method!r}; available: {', '.join(METHODS)}")
        if self.loss not in LOSSES:
            raise SpecificationError(f"unknown loss {self.loss!r}; available: {', '.join(LOSSES)}")
        for name in ("robust_scale", "rms_threshold", "max_threshold", "step_tolerance"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise SpecificationError(f"IKOptions.{name} must be a positive number, got {v!r}")
        if self.damping is not None and not (math.isfinite(self.damping) and self.damping >= 0):
            raise SpecificationError(f"IKOptions.damping must be >= 0 or None (automatic), got {self.damping!r}")
        for name in ("damping_gain", "min_damping", "max_damping", "rel_tolerance", "abs_tolerance"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise SpecificationError(f"IKOptions.{name} must be >= 0, got {v!r}")
        if self.passes not in (1, 2):
            raise SpecificationError(f"IKOptions.passes must be 1 or 2, got {self.passes!r}")
        for name in ("max_iterations", "min_markers", "reinit_gap"):
            v = getattr(self, name)
            if int(v) != v or v < 1:
                raise SpecificationError(f"IKOptions.{name} must be a positive integer, got {v!r}")
        if self.min_markers < 3:
            raise SpecificationError(f"IKOptions.min_markers must be at least 3, got {self.min_markers}")
        if self.min_damping > self.max_damping:
            raise SpecificationError(f"IKOptions.min_damping {self.min_damping} > max_damping {self.max_damping}")
        object.__setattr__(self, "nlp_options", MappingProxyType(dict(self.nlp_options)))

