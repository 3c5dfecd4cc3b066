"""One call that scores a reconstruction against a reference: samples, metrics, IoU, profile, warnings."""

from __future__ import annotations

import numpy as np
import trimesh

from hapticli.errors import InputError
from hapticli.evaluation.metrics import Directed, fscore, surface_metrics
from hapticli.evaluation.profile import ProfileMetrics, profile_metrics, section_polylines
from hapticli.evaluation.result import EvaluationResult, EvaluationSettings, MeshInfo
from hapticli.evaluation.sampling import SurfaceSamples, sample_surface
from hapticli.evaluation.volume import volumetric_iou
from hapticli.memory import check_memory

# Longest sides further apart than this factor look like a unit mix-up (mm vs m is 1000).
SCALE_WARNING_RATIO = 10.0
# Peak memory per surface sample of an evaluation (samples on both meshes, their normals, two k-d trees and
# the distances): 216-232 bytes measured at 1e6 and 3e6 samples (peak RSS slope), with a margin.
BYTES_PER_SAMPLE = 320


def check_transform(matrix: np.ndarray) -> np.ndarray:
    """A homogeneous 4x4 transform: finite, invertible, last row (0, 0, 0, 1)."""
    matrix = np.asarray(matrix, dtype=np.float64)
    if matrix.shape != (4, 4):
        raise InputError(f"reference transform must be 4x4, got shape {matrix.shape}")
    if not np.all(np.isfinite(matrix)):
        raise InputError("reference transform has non-finite entries")
    if not np.allclose(matrix[3], [0.0, 0.0, 0.0, 1.0]):
        raise InputError(f"reference transform's last row must be 0 0 0 1, got {matrix[3].tolist()}")
    if abs(np.linalg.det(matrix[:3, :3])) < 1e-12:
        raise InputError("reference transform is singular (its 3x3 part has zero determinant)")
    return matrix


def place_reference(reference: trimesh.Trimesh, transform: np.ndarray | None) -> trimesh.Trimesh:
    """The reference in the reconstruction's frame (a moved copy; the input is left alone)."""
    if transform is None:
        return reference
    placed = reference.copy()
    placed.apply_transform(check_transform(transform))
    return placed


def _frame_warnings(reconstruction: MeshInfo, reference: MeshInfo, settings: EvaluationSettings) -> list[str]:
    warnings = []
    ratio = reconstruction.longest_side / reference.longest_side
    if ratio > SCALE_WARNING_RATIO or ratio < 1.0 / SCALE_WARNING_RATIO:
        warnings.append(
            f"scales differ by {ratio:.3g}x (longest side {reconstruction.longest_side:.4g} vs reference "
            f"{reference.longest_side:.4g}): different units (mm vs m)?"
        )
    lo = np.maximum(reconstruction.bounds[0], reference.bounds[0])
    hi = np.minimum(reconstruction.bounds[1], reference.bounds[1])
    if np.any(lo > hi):
        warnings.append("the bounding boxes do not overlap: not in the same frame? (see --reference-transform)")
    if settings.tau is not None and reference.longest_side > 10.0:
        warnings.append(
            f"the reference is {reference.longest_side:.4g} units long: absolute tau {settings.tau:g} is in "
            "mesh units read as metres; millimetre meshes need scaling"
        )
    return warnings


def _profile(
    reconstruction: trimesh.Trimesh, reference: trimesh.Trimesh, ref_info: MeshInfo, settings: EvaluationSettings
) -> tuple[ProfileMetrics | None, str | None]:
    """The 2-D profile metrics in settings.plane (None, None without a plane; None and why when the
    reconstruction does not cross it); InputError when the plane misses the reference."""
    if settings.plane is None:
        return None, None
    ref_section = section_polylines(reference, settings.plane)
    if not ref_section:
        axis = settings.plane.axis
        raise InputError(
            f"the plane {settings.plane} does not cut the reference (its range there is "
            f"{ref_info.bounds[0][axis]:.4g} .. {ref_info.bounds[1][axis]:.4g})"
        )
    rec_section = section_polylines(reconstruction, settings.plane)
    if not rec_section:
        return None, f"the reconstruction does not cross the plane {settings.plane}"
    return profile_metrics(ref_section, rec_section, settings.plane, settings.profile_samples, settings.support), None


def evaluate_meshes(
    reconstruction: trimesh.Trimesh,
    reference: trimesh.Trimesh,
    settings: EvaluationSettings,
    names: tuple[str, str] = ("reconstruction", "reference"),
) -> EvaluationResult:
    """Score `reconstruction` against `reference` (moved by settings.reference_transform first)."""
    check_memory(BYTES_PER_SAMPLE * settings.samples, f"samples: {settings.samples} surface samples")
    reference = place_reference(reference, settings.reference_transform)
    rec_info, ref_info = MeshInfo.of(reconstruction, names[0]), MeshInfo.of(reference, names[1])
    warnings = _frame_warnings(rec_info, ref_info, settings)

    # Independent streams: the same stream on two identical meshes would put the samples on top of each other.
    rec_seed, ref_seed = np.random.SeedSequence(settings.seed).spawn(2)
    rec_samples = sample_surface(reconstruction, settings.samples, rec_seed)
    ref_samples = sample_surface(reference, settings.samples, ref_seed)
    ref_scored = ref_samples
    if settings.support is not None:
        keep = settings.support.touchable(ref_samples.points)
        if not keep.any():
            raise InputError(f"every reference sample lies on the support band {settings.support}")
        ref_scored = SurfaceSamples(ref_samples.points[keep], ref_samples.normals[keep])
    # Accuracy goes to the whole reference (the table side is real surface); completeness only from the
    # part the arm could touch.
    accuracy = Directed.between(rec_samples, ref_samples)
    completeness = Directed.between(ref_scored, rec_samples)
    tau_relative = settings.tau_relative * ref_info.longest_side

    volume = volumetric_iou(reconstruction, reference)
    if volume.reason:
        warnings.append(f"volumetric IoU not computed: {volume.reason}")

    profile, profile_reason = _profile(reconstruction, reference, ref_info, settings)
    if profile_reason:
        warnings.append(f"profile metrics not computed: {profile_reason}")
    return EvaluationResult(
        settings=settings,
        reconstruction=rec_info,
        reference=ref_info,
        reconstruction_samples=len(rec_samples.points),
        reference_samples=len(ref_samples.points),
        reference_samples_kept=len(ref_scored.points),
        surface=surface_metrics(accuracy, completeness),
        fscore_absolute=fscore(accuracy, completeness, settings.tau) if settings.tau is not None else None,
        fscore_relative=fscore(accuracy, completeness, tau_relative),
        volume=volume,
        profile=profile,
        profile_reason=profile_reason,
        warnings=warnings,
    )
