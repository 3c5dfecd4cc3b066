"""The outcome of one evaluation: every metric with the parameters and conventions that produced it."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import trimesh

from hapticli.evaluation.metrics import FScore, SurfaceMetrics
from hapticli.evaluation.profile import ProfileMetrics
from hapticli.evaluation.support import AxisPlane, SupportPlane
from hapticli.evaluation.volume import METHOD as IOU_METHOD
from hapticli.evaluation.volume import VolumeIoU

CONVENTIONS = {
    "distances": "nearest neighbour between dense surface samples (scipy cKDTree), in mesh units",
    "accuracy": "mean distance reconstruction -> reference; completeness: reference -> reconstruction",
    "chamfer_l1": "Occupancy Networks: 0.5 * (accuracy + completeness), unsquared distances",
    "chamfer_l2": "Occupancy Networks: 0.5 * (mean squared accuracy + mean squared completeness)",
    "fscore": "2PR/(P+R); P: reconstruction samples within tau of the reference, R: the reverse",
    "normal_consistency": "Occupancy Networks: 0.5 * (mean |n . n_nn| both ways), 1 = parallel normals",
    "hausdorff": "sample-based: max of the two directed maximum nearest-neighbour distances",
    "iou": IOU_METHOD,
    "support_plane": "reference samples on or below the support band are left out of completeness and recall",
    "profile": "2-D, in the section plane: arc-length samples, exact point-to-segment distances",
}


@dataclass(frozen=True)
class MeshInfo:
    """What was compared: size, closedness and extent of one mesh (after any transform)."""

    name: str
    vertices: int
    faces: int
    watertight: bool
    area: float
    volume: float | None
    bounds: np.ndarray  # (2, 3) min and max corner

    @classmethod
    def of(cls, mesh: trimesh.Trimesh, name: str) -> MeshInfo:
        return cls(
            name=name,
            vertices=len(mesh.vertices),
            faces=len(mesh.faces),
            watertight=bool(mesh.is_watertight),
            area=float(mesh.area),
            volume=float(mesh.volume) if mesh.is_watertight else None,
            bounds=np.array(mesh.bounds, dtype=np.float64),
        )

    @property
    def longest_side(self) -> float:
        return float(np.max(self.bounds[1] - self.bounds[0]))


@dataclass(frozen=True)
class EvaluationSettings:
    """The knobs of an evaluation; defaults follow Occupancy Networks (100k samples) and F-score at 1 %."""

    samples: int = 100_000
    seed: int = 0
    tau: float | None = None
    tau_relative: float = 0.01
    support: SupportPlane | None = None
    reference_transform: np.ndarray | None = None
    plane: AxisPlane | None = None
    profile_samples: int = 4096


@dataclass(frozen=True)
class EvaluationResult:
    settings: EvaluationSettings
    reconstruction: MeshInfo
    reference: MeshInfo
    reconstruction_samples: int
    reference_samples: int
    reference_samples_kept: int
    surface: SurfaceMetrics
    fscore_absolute: FScore | None
    fscore_relative: FScore
    volume: VolumeIoU
    profile: ProfileMetrics | None
    profile_reason: str | None
    warnings: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready data: one object with every metric, its parameters and the conventions."""
        data = _plain(self)
        data["reconstruction"]["longest_side"] = self.reconstruction.longest_side
        data["reference"]["longest_side"] = self.reference.longest_side
        data["conventions"] = dict(CONVENTIONS)
        return data


def _plain(value: Any) -> Any:
    if isinstance(value, AxisPlane):
        return str(value)
    if isinstance(value, SupportPlane):
        h = value.half_space
        return {"plane": str(value), "normal": h.normal.tolist(), "offset": h.offset, "band": value.band}
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value
