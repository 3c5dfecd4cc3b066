"""Planar 2-D profile metrics: the reference's section in the arm's plane against the reconstructed contour.

A planar arm only ever touches one section of the object, so the honest score of its reconstruction is
in that plane. Curves are resampled uniformly by arc length; distances are exact point-to-segment distances
to the other curve, so the means approximate the curve integrals (not a sample-to-sample approximation).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import trimesh

from hapticli.errors import InputError
from hapticli.evaluation.support import AxisPlane, SupportPlane

# Point-segment pairs per vectorised block: keeps memory near 100 MB whatever the curve sizes.
_BLOCK_PAIRS = 2_000_000


@dataclass(frozen=True)
class ProfileMetrics:
    """2-D Chamfer (L1, L2) and Hausdorff in `plane`, with both curves' lengths (in-plane coordinates)."""

    plane: AxisPlane
    accuracy: float
    completeness: float
    chamfer_l1: float
    chamfer_l2: float
    hausdorff: float
    reference_length: float
    reconstruction_length: float
    samples: int
    reference_samples_kept: int


def section_polylines(mesh: trimesh.Trimesh, plane: AxisPlane) -> list[np.ndarray]:
    """The mesh's cut by `plane` as 2-D polylines (K, 2) in the plane's (in_plane_axes) coordinates."""
    path = mesh.section(plane_normal=plane.normal, plane_origin=plane.origin)
    if path is None:
        return []
    axes = list(plane.in_plane_axes)
    return [np.asarray(line, dtype=np.float64)[:, axes] for line in path.discrete if len(line) >= 2]


def _segments(polylines: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    starts = np.concatenate([line[:-1] for line in polylines])
    ends = np.concatenate([line[1:] for line in polylines])
    return starts, ends


def curve_length(polylines: Sequence[np.ndarray]) -> float:
    starts, ends = _segments(polylines)
    return float(np.linalg.norm(ends - starts, axis=1).sum())


def sample_polylines(polylines: Sequence[np.ndarray], count: int) -> np.ndarray:
    """`count` points evenly spaced by arc length (midpoints of equal pieces) over all polylines together."""
    starts, ends = _segments(polylines)
    lengths = np.linalg.norm(ends - starts, axis=1)
    cumulative = np.concatenate([[0.0], np.cumsum(lengths)])
    s = (np.arange(count) + 0.5) * cumulative[-1] / count
    seg = np.clip(np.searchsorted(cumulative, s, side="right") - 1, 0, len(lengths) - 1)
    fraction = np.where(lengths[seg] > 0, (s - cumulative[seg]) / np.where(lengths[seg] > 0, lengths[seg], 1), 0)
    return starts[seg] + fraction[:, None] * (ends[seg] - starts[seg])


def distance_to_polylines(points: np.ndarray, polylines: Sequence[np.ndarray]) -> np.ndarray:
    """Exact Euclidean distance of each 2-D point to the nearest segment of `polylines`."""
    starts, ends = _segments(polylines)
    direction = ends - starts
    length2 = np.einsum("ij,ij->i", direction, direction)
    safe = np.where(length2 > 0, length2, 1.0)
    block = max(1, _BLOCK_PAIRS // len(starts))
    out = np.empty(len(points))
    for lo in range(0, len(points), block):
        p = points[lo : lo + block, None, :]
        t = np.clip(np.einsum("nmk,mk->nm", p - starts[None], direction) / safe, 0.0, 1.0)
        nearest = starts[None] + t[..., None] * direction[None]
        out[lo : lo + block] = np.sqrt(((p - nearest) ** 2).sum(axis=2).min(axis=1))
    return out


def _lift(points: np.ndarray, plane: AxisPlane) -> np.ndarray:
    lifted = np.full((len(points), 3), plane.offset)
    lifted[:, list(plane.in_plane_axes)] = points
    return lifted


def profile_metrics(
    reference: Sequence[np.ndarray],
    reconstruction: Sequence[np.ndarray],
    plane: AxisPlane,
    samples: int = 4096,
    support: SupportPlane | None = None,
) -> ProfileMetrics:
    """Compare two sets of 2-D polylines in `plane`; reference parts on the support band are not scored.

    Chamfer-L1/L2 as for surfaces (half the sum of the two mean (squared) distances), Hausdorff as the
    larger of the two directed maxima over the arc-length samples.
    """
    ref_points = sample_polylines(reference, samples)
    rec_points = sample_polylines(reconstruction, samples)
    if support is not None:
        ref_points = ref_points[support.touchable(_lift(ref_points, plane))]
    if len(ref_points) == 0:
        raise InputError(f"the whole reference section in {plane} lies on the support band {support}")
    accuracy = distance_to_polylines(rec_points, reference)
    completeness = distance_to_polylines(ref_points, reconstruction)
    acc, comp = float(accuracy.mean()), float(completeness.mean())
    return ProfileMetrics(
        plane=plane,
        accuracy=acc,
        completeness=comp,
        chamfer_l1=0.5 * (acc + comp),
        chamfer_l2=0.5 * (float(np.mean(accuracy**2)) + float(np.mean(completeness**2))),
        hausdorff=float(max(accuracy.max(), completeness.max())),
        reference_length=curve_length(reference),
        reconstruction_length=curve_length(reconstruction),
        samples=samples,
        reference_samples_kept=len(ref_points),
    )
