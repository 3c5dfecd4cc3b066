"""Surface metrics against analytic answers and against an independent cKDTree computation.

Tolerances come from the geometry of the test meshes and from the sampling statistics: a nearest-neighbour
distance between samples is never below the true surface distance, and exceeds it by the lateral distance R
to the nearest target sample, where for area density rho, pi*rho*R^2 ~ Exp(1) (planar Poisson process).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree
from support.shared import shared_mesh

from hapticli.errors import InputError
from hapticli.evaluation.evaluate import evaluate_meshes
from hapticli.evaluation.metrics import Directed
from hapticli.evaluation.result import EvaluationSettings
from hapticli.evaluation.sampling import SurfaceSamples, sample_surface
from hapticli.evaluation.support import SupportPlane
from hapticli.meshing.surface import HalfSpace

N = 20_000


def face_plane_radius(sphere: trimesh.Trimesh) -> float:
    """Smallest distance of a face plane from the centre: the mesh lies in the shell [this, radius]."""
    return float(np.min(np.einsum("ij,ij->i", sphere.face_normals, sphere.triangles[:, 0])))


def settings(**kw) -> EvaluationSettings:
    return EvaluationSettings(samples=N, seed=3, **kw)


def test_concentric_spheres_chamfer_fscore_hausdorff_normals() -> None:
    r1, r2 = 1.0, 1.2
    inner, outer = trimesh.creation.icosphere(4, radius=r1), trimesh.creation.icosphere(4, radius=r2)
    rho1, rho2 = face_plane_radius(inner), face_plane_radius(outer)
    gap = r2 - r1
    low, high = rho2 - r1, r2 - rho1  # every true surface-to-surface distance lies in [low, high]
    # E[R^2] = 1/(pi rho) on the sparser (inner) surface; sqrt(g^2 + R^2) <= g + R^2 / (2 g).
    mean_r2 = inner.area / (math.pi * N)
    noise = 4 * mean_r2 / math.sqrt(N)  # std of R^2 equals its mean (exponential)

    result = evaluate_meshes(inner, outer, settings(tau=1.5 * gap))
    s = result.surface
    assert low <= s.chamfer_l1 <= high + mean_r2 / (2 * low) + noise
    assert low**2 <= s.chamfer_l2 <= high**2 + mean_r2 + noise
    # Every NN distance is >= low > 0.9 gap and (given the density) far below 1.5 gap.
    assert result.fscore_absolute is not None and result.fscore_absolute.fscore == 1.0
    below = evaluate_meshes(inner, outer, settings(tau=0.9 * gap)).fscore_absolute
    assert below is not None and below.fscore == 0.0 and below.precision == 0.0 and below.recall == 0.0
    # Largest lateral distance of N exponentials: (ln N + 10) / (pi rho) fails with probability ~e^-10.
    r2_max = (math.log(N) + 10) * inner.area / (math.pi * N)
    assert low <= s.hausdorff <= high + r2_max / (2 * low)
    # Matched normals differ by at most the facet tilt (the largest angle between a face normal and the
    # radial direction anywhere on the face, i.e. at its vertices) at both ends plus the angle theta
    # between the two samples seen from the centre: |p - q|^2 >= (|q| - |p|)^2 + 2 |p| |q| (1 - cos theta)
    # with |p - q| <= Hausdorff and |q| - |p| >= low.
    radial = inner.triangles / np.linalg.norm(inner.triangles, axis=2, keepdims=True)
    tilt = float(np.arccos(np.min(np.einsum("fj,fvj->fv", inner.face_normals, radial))))
    theta = math.acos(1 - (s.hausdorff**2 - low**2) / (2 * rho1 * rho2))
    bound = math.cos(2 * tilt + theta)
    assert bound <= s.normal_consistency <= 1.0
    assert result.volume.iou == pytest.approx((r1 / r2) ** 3, rel=1e-9)


def test_box_against_shifted_box_matches_exact_surface_distance() -> None:
    d = 0.1
    a = trimesh.creation.box(extents=(1, 1, 1))
    b = a.copy()
    b.apply_translation((d, 0, 0))
    # Exact mean distance of A's surface to B's (derivation: -x face d; +x face (1-(1-2d)^3)/6;
    # four side faces d^2/2 each), the same both ways by symmetry.
    exact = (d + (1 - (1 - 2 * d) ** 3) / 6 + 4 * d**2 / 2) / 6
    result = evaluate_meshes(a, b, settings())
    s = result.surface
    se = 4 * 0.1 / math.sqrt(N)  # distances lie in [0, ~0.1]: std <= 0.1
    # NN to samples >= exact distance; excess <= E[R] <= 1/(2 sqrt(rho/2)) even at edges (half a disc).
    assert exact - se <= s.accuracy <= exact + 1 / (2 * math.sqrt(N / 6 / 2)) + se
    assert exact - se <= s.completeness <= exact + 1 / (2 * math.sqrt(N / 6 / 2)) + se
    assert result.volume.iou == pytest.approx((1 - d) / (1 + d), rel=1e-9)


def _own_samples(mesh: trimesh.Trimesh, count: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Area-uniform samples drawn here, without trimesh.sample: barycentric with the square-root trick."""
    face = rng.choice(len(mesh.faces), size=count, p=mesh.area_faces / mesh.area)
    u, v = rng.random(count), rng.random(count)
    su = np.sqrt(u)
    tri = mesh.triangles[face]
    pts = (1 - su)[:, None] * tri[:, 0] + (su * (1 - v))[:, None] * tri[:, 1] + (su * v)[:, None] * tri[:, 2]
    return pts, mesh.face_normals[face]


def _independent(rec: trimesh.Trimesh, ref: trimesh.Trimesh, tau: float, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    pr, nr = _own_samples(rec, N, rng)
    pf, nf = _own_samples(ref, N, rng)
    d_acc, i_acc = cKDTree(pf).query(pr)
    d_comp, i_comp = cKDTree(pr).query(pf)
    nc = 0.5 * (np.abs((nr * nf[i_acc]).sum(1)).mean() + np.abs((nf * nr[i_comp]).sum(1)).mean())
    p, r = np.mean(d_acc < tau), np.mean(d_comp < tau)
    return np.array(
        [
            0.5 * (d_acc.mean() + d_comp.mean()),
            0.5 * ((d_acc**2).mean() + (d_comp**2).mean()),
            nc,
            2 * p * r / (p + r),
        ]
    )


def test_agrees_with_independent_ckdtree_on_a_real_mesh() -> None:
    ref = trimesh.load(shared_mesh("YcbMustardBottle.stl"))  # metres, ~0.19 m tall
    rec = ref.copy()
    rec.apply_transform(trimesh.transformations.rotation_matrix(0.05, (0, 0, 1), ref.centroid))
    rec.apply_translation((0.002, -0.001, 0.001))
    tau = 0.003
    result = evaluate_meshes(rec, ref, settings(tau=tau))
    ours = np.array(
        [
            result.surface.chamfer_l1,
            result.surface.chamfer_l2,
            result.surface.normal_consistency,
            result.fscore_absolute.fscore,
        ]
    )
    runs = np.array([_independent(rec, ref, tau, seed) for seed in range(12)])
    spread = runs.std(axis=0, ddof=1)
    # ours and the mean of 12 runs are independent estimates of the same expectation.
    assert np.all(np.abs(ours - runs.mean(axis=0)) <= 4 * spread * math.sqrt(1 + 1 / len(runs)))


def test_support_plane_leaves_out_the_untouchable_bottom() -> None:
    reference = trimesh.creation.box(extents=(1, 1, 1))
    reference.apply_translation((0.5, 0.5, 0.5))  # standing on z = 0
    bottom = reference.face_normals[:, 2] < -0.5
    open_box = trimesh.Trimesh(reference.vertices, reference.faces[~bottom])  # what an arm from above sees
    band = 1e-3
    support = SupportPlane(HalfSpace(np.array([0.0, 0.0, 1.0]), 0.0), band)
    tau = 0.05
    without = evaluate_meshes(open_box, reference, settings(tau=tau))
    with_support = evaluate_meshes(open_box, reference, settings(tau=tau, support=support))
    assert without.volume.iou is None and "not watertight" in without.volume.reason

    p = (1 + 4 * (1 - band)) / 6  # reference area above the band
    kept = with_support.reference_samples_kept
    assert abs(kept - N * p) <= 4 * math.sqrt(N * p * (1 - p))
    assert without.reference_samples_kept == N
    # Accuracy still goes to the whole reference: identical samples, identical numbers.
    assert with_support.surface.accuracy == without.surface.accuracy
    # Without: bottom points lie min(x, 1-x, y, 1-y) from the walls, mean 1/6, on 1/6 of the area.
    se = 4 * 0.5 / math.sqrt(N)
    assert without.surface.completeness >= (1 / 6) * (1 / 6) - se
    assert with_support.surface.completeness <= 1 / (2 * math.sqrt(N / 5 / 2)) + se
    assert with_support.fscore_absolute.recall == 1.0
    assert without.fscore_absolute.recall < 1.0


def test_support_plane_above_everything_is_an_input_error() -> None:
    box = trimesh.creation.box(extents=(1, 1, 1))
    with pytest.raises(InputError, match="support band"):
        evaluate_meshes(box, box, settings(support=SupportPlane(HalfSpace(np.array([0.0, 0.0, 1.0]), 5.0), 0.0)))


def test_reference_transform_moves_the_reference_into_the_mesh_frame() -> None:
    rec = trimesh.creation.icosphere(3, radius=1.0)
    ref = trimesh.creation.icosphere(3, radius=1.1)
    shift = np.array([3.0, -2.0, 0.5])
    moved = ref.copy()
    moved.apply_translation(-shift)  # the reference as stored in its own frame
    transform = np.eye(4)
    transform[:3, 3] = shift
    direct = evaluate_meshes(rec, ref, settings())
    via = evaluate_meshes(rec, moved, settings(reference_transform=transform))
    assert via.surface.chamfer_l1 == pytest.approx(direct.surface.chamfer_l1, rel=1e-9)
    assert via.volume.iou == pytest.approx(direct.volume.iou, rel=1e-9)
    far = evaluate_meshes(rec, moved, settings())
    assert any("do not overlap" in w for w in far.warnings)


def test_unit_mixup_warns() -> None:
    metres = trimesh.creation.icosphere(2, radius=0.05)
    millimetres = trimesh.creation.icosphere(2, radius=50.0)
    result = evaluate_meshes(metres, millimetres, EvaluationSettings(samples=2000))
    assert any("scales differ" in w and "units" in w for w in result.warnings)
    same = evaluate_meshes(metres, metres, EvaluationSettings(samples=2000))
    assert not same.warnings


def test_normal_consistency_both_ways_on_a_lid_against_its_box() -> None:
    box = trimesh.creation.box(extents=(1, 1, 1))
    top = box.face_normals[:, 2] > 0.5
    lid = trimesh.Trimesh(box.vertices, box.faces[top])  # only the top face of the box
    result = evaluate_meshes(lid, box, settings())
    s = result.surface
    # Reference -> lid: top and bottom samples meet the lid's normal (|dot| = 1), side samples are
    # perpendicular to it (0); so the mean is the binomial fraction of samples on top and bottom, 1/3.
    p = 1 / 3
    assert abs(s.normal_completeness - p) <= 4 * math.sqrt(p * (1 - p) / N)
    # Lid -> reference: |dot| = 1 unless a lid sample is nearer a side sample than any top sample, which
    # needs its edge distance below R (top-face spacing): area fraction <= 4 E[R] = 2 / sqrt(rho).
    miss = 2 / math.sqrt(N / 6)
    assert 1 - miss - 4 * math.sqrt(miss / N) <= s.normal_accuracy <= 1.0
    assert s.normal_consistency == pytest.approx(0.5 * (s.normal_accuracy + s.normal_completeness))
    # Hausdorff: bottom samples are 1 below the lid (plus a lateral offset to the nearest lid sample:
    # the largest of N is below (ln N + 10) / (pi rho) in square); lid samples are on the box's top.
    r2_max = (math.log(N) + 10) / (math.pi * N)
    assert 1.0 <= s.hausdorff_completeness <= math.sqrt(1.0 + r2_max)
    assert s.hausdorff_accuracy <= math.sqrt(r2_max * 6)
    assert s.hausdorff == s.hausdorff_completeness
    # Orientation does not matter (|dot|): inside-out normals give the same numbers.
    a, b = sample_surface(lid, 1000, 1), sample_surface(box, 1000, 2)
    flipped = SurfaceSamples(a.points, -a.normals)
    assert np.array_equal(Directed.between(flipped, b).normal_dot, Directed.between(a, b).normal_dot)
