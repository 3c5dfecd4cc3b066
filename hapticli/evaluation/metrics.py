"""Surface metrics from dense samples, as Occupancy Networks (Mescheder et al. 2019) compute them.

Nearest neighbours are between samples (scipy cKDTree), not to the exact surface: every distance is biased
upwards by about the sample spacing, which is why 100k samples are the default.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from hapticli.evaluation.sampling import SurfaceSamples


@dataclass(frozen=True)
class Directed:
    """Nearest-neighbour distance of every sample of one surface to the samples of the other."""

    distance: np.ndarray
    normal_dot: np.ndarray  # |n_source . n_target| of the nearest neighbour

    @classmethod
    def between(cls, source: SurfaceSamples, target: SurfaceSamples) -> Directed:
        distance, index = cKDTree(target.points).query(source.points, k=1, workers=-1)
        dots = np.abs(np.einsum("ij,ij->i", source.normals, target.normals[index]))
        return cls(distance=np.asarray(distance), normal_dot=dots)


@dataclass(frozen=True)
class FScore:
    """Precision (reconstruction within tau of the reference), recall (the reverse), harmonic mean."""

    tau: float
    precision: float
    recall: float
    fscore: float


@dataclass(frozen=True)
class SurfaceMetrics:
    """Both directions: accuracy = reconstruction -> reference, completeness = reference -> reconstruction."""

    accuracy: float
    completeness: float
    accuracy_squared: float
    completeness_squared: float
    chamfer_l1: float
    chamfer_l2: float
    normal_accuracy: float
    normal_completeness: float
    normal_consistency: float
    hausdorff: float
    hausdorff_accuracy: float
    hausdorff_completeness: float


def surface_metrics(accuracy: Directed, completeness: Directed) -> SurfaceMetrics:
    """Chamfer-L1/L2 = half the sum of the two mean (squared) distances; normal consistency alike."""
    acc, comp = float(accuracy.distance.mean()), float(completeness.distance.mean())
    acc2, comp2 = float(np.mean(accuracy.distance**2)), float(np.mean(completeness.distance**2))
    n_acc, n_comp = float(accuracy.normal_dot.mean()), float(completeness.normal_dot.mean())
    h_acc, h_comp = float(accuracy.distance.max()), float(completeness.distance.max())
    return SurfaceMetrics(
        accuracy=acc,
        completeness=comp,
        accuracy_squared=acc2,
        completeness_squared=comp2,
        chamfer_l1=0.5 * (acc + comp),
        chamfer_l2=0.5 * (acc2 + comp2),
        normal_accuracy=n_acc,
        normal_completeness=n_comp,
        normal_consistency=0.5 * (n_acc + n_comp),
        hausdorff=max(h_acc, h_comp),
        hausdorff_accuracy=h_acc,
        hausdorff_completeness=h_comp,
    )


def fscore(accuracy: Directed, completeness: Directed, tau: float) -> FScore:
    """F-score at tau (Tatarchenko et al. 2019): a sample counts when its nearest neighbour is within tau."""
    precision = float(np.mean(accuracy.distance < tau))
    recall = float(np.mean(completeness.distance < tau))
    total = precision + recall
    return FScore(tau=tau, precision=precision, recall=recall, fscore=2 * precision * recall / total if total else 0.0)


def mean_surface_gap(a: trimesh.Trimesh, b: trimesh.Trimesh, samples: int = 4000, seed: int = 3) -> float:
    """Symmetric mean distance from seeded samples of each mesh to the other's exact surface.

    Unlike Chamfer between two sample sets it has no sampling floor: identical meshes give 0, which is
    what comparing two meshing paths (fast vs reference) needs."""
    pa = trimesh.sample.sample_surface(a, samples, seed=seed)[0]
    pb = trimesh.sample.sample_surface(b, samples, seed=seed + 1)[0]
    return 0.5 * float(
        trimesh.proximity.closest_point(b, pa)[1].mean() + trimesh.proximity.closest_point(a, pb)[1].mean()
    )
