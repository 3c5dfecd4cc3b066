"""The reconstruct workflow: contacts -> GPIS (with or without normals) -> watertight mesh.

Chooses the planar path (2-D GPIS, marching squares, extruded contour) when every contact lies in one
plane, else the 3-D path (marching cubes). Library code: no files, no printing; the CLI calls it.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np
import psutil
import trimesh

from hapticli.errors import InputError
from hapticli.gpis.local import LocalGPIS, fit_local
from hapticli.gpis.model import GPISModel, Hyper, dense_bytes, fit
from hapticli.meshing.grid import Progress
from hapticli.meshing.planar import Plane, contour_field, extrude, fit_plane, is_planar
from hapticli.meshing.surface import HalfSpace, mesh_field

log = logging.getLogger(__name__)

METHODS = ("auto", "dense", "local")
DENSE_LIMIT = 2500  # contacts: a dense fit of 10^4 unknowns takes seconds; beyond, local experts are faster


@dataclass
class ReconstructOptions:
    normals: bool = True
    kernel: str = "thin-plate"
    prior: str = "sphere"
    margin: float = 1.5
    length_scale: float | None = None
    value_noise: float = 1e-3
    normal_noise: float = 0.05
    interior: list[np.ndarray] = field(default_factory=list)
    resolution: int = 128
    support: HalfSpace | None = None
    planar: bool | None = None  # None: detect
    depth: float | None = None  # extrusion depth of planar data; None: half the contour's extent
    variance: bool = False
    method: str = "auto"


@dataclass
class Reconstruction:
    mesh: trimesh.Trimesh
    model: GPISModel | LocalGPIS
    plane: Plane | None = None  # planar path only
    contours: list[np.ndarray] | None = None  # planar path: closed contours in plane coordinates
    points2d: np.ndarray | None = None
    normals2d: np.ndarray | None = None
    evaluated: int = 0  # grid nodes evaluated exactly
    variance: np.ndarray | None = None  # per mesh vertex


def choose_method(n_contacts: int, dim: int, with_normals: bool, method: str) -> str:
    """'dense' up to DENSE_LIMIT contacts (and while it fits in memory), else 'local' experts."""
    if method not in METHODS:
        raise InputError(f"unknown method '{method}' (choose {', '.join(METHODS)})")
    if method != "auto":
        return method
    if not with_normals:
        return "dense"  # the positions-only baseline is a global fit
    fits = dense_bytes(n_contacts, dim, True) < 0.5 * psutil.virtual_memory().available
    return "dense" if n_contacts <= DENSE_LIMIT and fits else "local"


def _fit(
    points: np.ndarray, normals: np.ndarray, opts: ReconstructOptions, interior: np.ndarray | None
) -> GPISModel | LocalGPIS:
    hyper = Hyper(opts.kernel, opts.margin, opts.length_scale, opts.value_noise, opts.normal_noise, opts.prior)
    method = choose_method(len(points), points.shape[1], opts.normals, opts.method)
    log.info("GPIS method: %s (%d contacts)", method, len(points))
    if method == "local":
        return fit_local(points, normals if opts.normals else None, hyper)
    return fit(points, normals if opts.normals else None, interior=interior, **vars(hyper))


def reconstruct(
    points: np.ndarray, normals: np.ndarray, opts: ReconstructOptions, progress: Progress | None = None
) -> Reconstruction:
    """Reconstruct a watertight mesh from contacts (positions and unit outward normals, base frame)."""
    if opts.resolution < 8:
        raise InputError(f"--resolution must be at least 8, got {opts.resolution}")
    planar = is_planar(points) if opts.planar is None else opts.planar
    interior = np.array(opts.interior) if opts.interior else None
    if not planar:
        model = _fit(points, normals, opts, interior)
        mesh, _, evaluated = mesh_field(model, points, opts.resolution, opts.support, progress)
        return _with_variance(Reconstruction(mesh, model, evaluated=evaluated), opts)
    plane = fit_plane(points)
    log.info("planar contacts: reconstructing a 2-D profile in the plane with normal %s", np.round(plane.normal, 3))
    p2, n2 = plane.to_plane(points), plane.vectors_to_plane(normals)
    model = _fit(p2, n2, opts, None if interior is None else plane.to_plane(interior))
    field2d = model
    if opts.support is not None:
        n_in = np.array([opts.support.normal @ plane.e1, opts.support.normal @ plane.e2])
        if np.linalg.norm(n_in) < 1e-6:
            log.warning("the support plane is parallel to the contacts' plane: ignored")
        else:
            scale = np.linalg.norm(n_in)
            field2d = HalfSpace(n_in / scale, (opts.support.offset - opts.support.normal @ plane.origin) / scale).clip(
                model
            )
    contours, _ = contour_field(field2d, p2, opts.resolution, progress)
    extent = float(np.ptp(np.vstack(contours), axis=0).max())
    mesh = extrude(contours, plane, opts.depth if opts.depth else 0.5 * extent)
    rec = Reconstruction(mesh, model, plane, contours, p2, n2)
    return _with_variance(rec, opts)


def _with_variance(rec: Reconstruction, opts: ReconstructOptions) -> Reconstruction:
    if opts.variance:
        x = rec.mesh.vertices if rec.plane is None else rec.plane.to_plane(rec.mesh.vertices)
        _, rec.variance = rec.model(x, var=True)
    return rec
