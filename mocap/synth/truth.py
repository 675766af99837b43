"""The ground truth of a synthetic capture: what was captured and everything that was done to it.

:class:`Truth` is a frozen record of arrays (read-only) and JSON text; :meth:`Truth.save` writes an
``.npz`` (compressed, no pickles) atomically, :meth:`Truth.load` reads it back and checks the format
version. The keys are documented in :data:`TRUTH_KEYS` (and in the README section of this package).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from mocap.atomic import atomic_path
from mocap.errors import FormatError
from mocap.motion import Motion
from mocap.rigs import Rig, rig_from_dict

__all__ = ["TRUTH_KEYS", "TRUTH_VERSION", "Truth"]

TRUTH_VERSION = 1

#: Every key of a truth file: shape (F frames, M markers, J joints, D DOFs, S sites, C cameras,
#: K swaps, N spikes), unit and meaning.
TRUTH_KEYS = {
    "version": "() int, format version of the truth file",
    "rate": "() float, frames per second",
    "motion": "() str, the motion's name",
    "seed": "() int, the seed the capture was drawn from (-1 if a Generator was passed)",
    "spec_json": "() str, the CaptureSpec as JSON (every parameter of the motion, subject, artifacts, studio)",
    "subject_json": "() str, the true subject as rig JSON (mocap.rigs.rig_to_dict): skeleton, markers with their "
                    "true offsets, sites",
    "marker_names": "(M,) str",
    "marker_joints": "(M,) str, the joint each marker rides on",
    "marker_offsets": "(M, 3) m, true marker offsets in their joint frames",
    "nominal_marker_offsets": "(M, 3) m, offsets before misplacement (the rig's, scaled with the subject)",
    "segment_scales": "(J,) length factor of the segment starting at each joint (1 = the base rig)",
    "markers_clean": "(F, M, 3) m, Z up: rigid forward kinematics of q with the true offsets, before any artifact",
    "soft_tissue": "(F, M, 3) m: soft-tissue displacement; markers_clean + soft_tissue is where the markers were",
    "noise": "(F, M, 3) m: measurement error (Gaussian noise, or the triangulation error in optical mode) added "
             "to markers_clean + soft_tissue; NaN where the sample is missing",
    "gap_mask": "(F, M) bool: sample missing in the capture (occlusion_mask | dropout_mask)",
    "occlusion_mask": "(F, M) bool: seen by fewer than min_cameras cameras (optical mode; else all False)",
    "dropout_mask": "(F, M) bool: dropped by the requested gap fraction",
    "swap_mask": "(F, M) bool: the sample carries another marker's trajectory (a label swap)",
    "swap_events": "(K, 4) int: start frame, stop frame (exclusive), marker a, marker b of each swap",
    "spike_mask": "(F, M) bool: the sample is a single-frame outlier",
    "spike_events": "(N, 2) int: frame, marker of each spike",
    "spike_offsets": "(N, 3) m: the displacement of each spike",
    "joint_names": "(J,) str",
    "joint_positions": "(F, J, 3) m, world positions of the joint origins",
    "world_T_joint": "(F, J, 4, 4) world transforms of the joints",
    "dof_names": "(D,) str",
    "q": "(F, D) the subject's pose (radians, metres), inside the joint limits",
    "contacts": "(F, 2) bool, left and right foot planted flat (heel and ball sole sites on the floor, still)",
    "contact_sites": "(6,) str: heel_sole_l, ball_sole_l, toe_tip_l, heel_sole_r, ball_sole_r, toe_tip_r",
    "site_contacts": "(F, 6) bool: that site is on the floor and still (heel rocker, flat foot, toe push-off)",
    "site_names": "(S,) str",
    "site_positions": "(F, S, 3) m",
    "camera_names": "(C,) str (C = 0 without the optical studio)",
    "camera_matrices": "(C, 3, 3) OpenCV intrinsics K",
    "camera_distortion": "(C, 5) OpenCV k1, k2, p1, p2, k3",
    "camera_rvecs": "(C, 3) Rodrigues vectors, x_cam = R x_world + t",
    "camera_tvecs": "(C, 3) m",
    "camera_image_size": "(C, 2) int width, height in pixels",
    "camera_views": "(F, M) int, how many cameras saw each marker (optical mode; else 0)",
}

_STRINGS = {"marker_names", "marker_joints", "joint_names", "dof_names", "contact_sites", "site_names", "camera_names"}
_SCALARS = {"version": int, "rate": float, "motion": str, "seed": int, "spec_json": str, "subject_json": str}


@dataclass(frozen=True, eq=False)
class Truth:
    """The ground truth of a synthetic capture (see :data:`TRUTH_KEYS` for every field)."""

    version: int
    rate: float
    motion: str
    seed: int
    spec_json: str
    subject_json: str
    marker_names: np.ndarray
    marker_joints: np.ndarray
    marker_offsets: np.ndarray
    nominal_marker_offsets: np.ndarray
    segment_scales: np.ndarray
    markers_clean: np.ndarray
    soft_tissue: np.ndarray
    noise: np.ndarray
    gap_mask: np.ndarray
    occlusion_mask: np.ndarray
    dropout_mask: np.ndarray
    swap_mask: np.ndarray
    swap_events: np.ndarray
    spike_mask: np.ndarray
    spike_events: np.ndarray
    spike_offsets: np.ndarray
    joint_names: np.ndarray
    joint_positions: np.ndarray
    world_T_joint: np.ndarray
    dof_names: np.ndarray
    q: np.ndarray
    contacts: np.ndarray
    contact_sites: np.ndarray
    site_contacts: np.ndarray
    site_names: np.ndarray
    site_positions: np.ndarray
    camera_names: np.ndarray
    camera_matrices: np.ndarray
    camera_distortion: np.ndarray
    camera_rvecs: np.ndarray
    camera_tvecs: np.ndarray
    camera_image_size: np.ndarray
    camera_views: np.ndarray

    def __post_init__(self) -> None:
        for f in fields(self):
            if f.name in _SCALARS:
                object.__setattr__(self, f.name, _SCALARS[f.name](getattr(self, f.name)))
                continue
            v = getattr(self, f.name)
            a = np.array(v, dtype=str if f.name in _STRINGS else None, copy=True)
            a.flags.writeable = False
            object.__setattr__(self, f.name, a)
        F, M = self.markers_clean.shape[:2]
        for name in ("soft_tissue", "noise"):
            if getattr(self, name).shape != (F, M, 3):
                raise ValueError(f"Truth.{name} must be ({F}, {M}, 3), got {getattr(self, name).shape}")
        for name in ("gap_mask", "occlusion_mask", "dropout_mask", "swap_mask", "spike_mask", "camera_views"):
            if getattr(self, name).shape != (F, M):
                raise ValueError(f"Truth.{name} must be ({F}, {M}), got {getattr(self, name).shape}")

    # --- convenience ------------------------------------------------------------------------------
    @property
    def n_frames(self) -> int:
        return int(self.markers_clean.shape[0])

    @property
    def markers_true(self) -> np.ndarray:
        """``(F, M, 3)`` where the markers physically were: ``markers_clean + soft_tissue``."""
        return self.markers_clean + self.soft_tissue

    def subject(self) -> Rig:
        """The true subject as a :class:`~mocap.rigs.Rig` (skeleton, markers with true offsets, sites)."""
        return rig_from_dict(json.loads(self.subject_json), source="truth subject_json")

    def motion_of_subject(self) -> Motion:
        """The true motion: the subject's skeleton posed by ``q`` at ``rate``."""
        return Motion(self.subject().skeleton, self.q, self.rate, {"synthetic": True, "motion": self.motion})

    def spec(self) -> dict:
        return json.loads(self.spec_json)

    def artifact_summary(self) -> dict:
        """What was done to the capture, measured from the truth itself (JSON-able)."""
        F, M = self.gap_mask.shape
        ok = np.isfinite(self.noise[..., 0]) & ~self.swap_mask & ~self.spike_mask
        err = np.linalg.norm(self.noise[ok], axis=-1) if ok.any() else np.zeros(0)
        st = np.linalg.norm(self.soft_tissue, axis=-1)
        out = {
            "frames": F, "markers": M,
            "gap_fraction": float(self.gap_mask.mean()),
            "dropout_fraction": float(self.dropout_mask.mean()),
            "occluded_fraction": float(self.occlusion_mask.mean()),
            "swaps": len(self.swap_events), "swapped_samples": int(self.swap_mask.sum()),
            "spikes": int(self.spike_mask.sum()),
            "noise_sigma_mm": float(np.nanstd(self.noise[ok]) * 1000) if ok.any() else 0.0,
            "measurement_error_median_mm": float(np.median(err) * 1000) if err.size else 0.0,
            "measurement_error_p95_mm": float(np.percentile(err, 95) * 1000) if err.size else 0.0,
            "soft_tissue_rms_mm": float(np.sqrt((st ** 2).mean()) * 1000),
            "soft_tissue_max_mm": float(st.max() * 1000) if st.size else 0.0,
            "cameras": len(self.camera_names),
        }
        return out

    # --- files ------------------------------------------------------------------------------------
    def to_arrays(self) -> dict[str, np.ndarray]:
        out = {}
        for f in fields(self):
            v = getattr(self, f.name)
            out[f.name] = np.array(v, dtype=str) if f.name in _SCALARS and isinstance(v, str) else np.asarray(v)
        return out

    def save(self, path: str | Path) -> Path:
        """Write a compressed ``.npz`` atomically (the suffix must be ``.npz``); returns the path."""
        path = Path(path)
        if path.suffix.lower() != ".npz":
            raise FormatError(path, None, "a truth file must end in .npz")
        with atomic_path(path) as tmp, open(tmp, "wb") as fh:
            # numpy's stub lets a ** mapping fill allow_pickle (bool); these keys are array names
            np.savez_compressed(fh, **self.to_arrays())  # type: ignore[arg-type]
        return path

    @classmethod
    def load(cls, path: str | Path) -> Truth:
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = {k: data[k] for k in data.files}
        except (OSError, ValueError) as exc:
            raise FormatError(path, None, f"cannot read truth file: {exc}") from None
        missing = [f.name for f in fields(cls) if f.name not in arrays]
        if missing:
            raise FormatError(path, None, f"not a synthetic-capture truth file: missing {', '.join(missing)}")
        version = int(arrays["version"])
        if version != TRUTH_VERSION:
            raise FormatError(path, "version", f"truth format version {version}; this reader knows {TRUTH_VERSION}")
        kwargs = {}
        for f in fields(cls):
            a = arrays[f.name]
            kwargs[f.name] = a.item() if f.name in _SCALARS else a
        return cls(**kwargs)
