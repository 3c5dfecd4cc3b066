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
from hapticli.gpis.hyper import Hyper, check_choice, check_positive, option
from hapticli.gpis.local import LocalGPIS, fit_local
from hapticli.gpis.model import GPISModel, dense_bytes, fit
from hapticli.memory import GIB, MEMORY_SHARE, memory_limit
from hapticli.meshing.grid import Grid, Progress
from hapticli.meshing.planar import Plane, contour_field, extrude, fit_plane, is_planar
from hapticli.meshing.surface import HalfSpace, box_around, mesh_field

log = logging.getLogger(__name__)

METHODS = ("auto", "dense", "local")
DENSE_LIMIT = 2500  # contacts: a dense fit of 10^4 unknowns takes seconds; beyond, local experts are faster
# measured (fit_local on 10^4 contacts of a sphere, the stairs, the mustard bottle): 86-118 kB of expert
# factors per contact; grid: sample_near_surface + marching cubes peaked at 22-23 B per node
LOCAL_BYTES_PER_CONTACT = 160_000
GRID_BYTES_PER_NODE = 32


@dataclass
class ReconstructOptions:
    """Everything a reconstruction depends on besides the contacts (the CLI's options are built from it)."""

    normals: bool = True
    hyper: Hyper = field(default_factory=Hyper)
    interior: list[np.ndarray] = field(default_factory=list)
    resolution: int = option(128, "Grid cells along the longest side.")
    support: HalfSpace | None = None
    planar: bool | None = None  # None: detect
    depth: float | None = option(None, "Extrusion depth of a planar profile [m] (default: half its extent).")
    variance: bool = False
    method: str = option(
        "auto",
        f"dense: one exact GP; local: blended local experts (for many contacts); auto: dense up to {DENSE_LIMIT}.",
        METHODS,
    )

    def check(self) -> None:
        """Every value finite and in range; errors name the parameter (`resolution`), not a CLI flag."""
        self.hyper.check()
        check_choice("method", self.method, METHODS)
        if not isinstance(self.resolution, int | np.integer) or self.resolution < 8:
            raise InputError.naming(f"{{resolution}} must be an integer >= 8, got {self.resolution}")
        check_positive("depth", self.depth, optional=True)
        if any(not np.isfinite(p).all() for p in self.interior):
            raise InputError.naming("{interior} must be finite points")
        if self.support is not None and not (
            np.isfinite(self.support.normal).all() and np.isfinite(self.support.offset)
        ):
            raise InputError.naming("{support} must be a finite plane")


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
    check_choice("method", method, METHODS)
    if method != "auto":
        return method
    if not with_normals:
        return "dense"  # the positions-only baseline is a global fit
    fits = dense_bytes(n_contacts, dim, True) < 0.5 * psutil.virtual_memory().available
    return "dense" if n_contacts <= DENSE_LIMIT and fits else "local"


def check_memory(points: np.ndarray, opts: ReconstructOptions, method: str) -> None:
    """Refuse, before allocating, a reconstruction whose model and grid would not fit in memory."""
    n, dim = points.shape
    model = dense_bytes(n, dim, opts.normals) if method == "dense" else n * LOCAL_BYTES_PER_CONTACT
    lo, hi = box_around(points, opts.support if dim == 3 else None)
    grid = GRID_BYTES_PER_NODE * float(np.prod(Grid.around(lo, hi, opts.resolution).shape, dtype=float))
    limit = memory_limit()
    if model + grid <= limit:
        return
    what = f"{{resolution}} {opts.resolution} (grid {grid / GIB:.3g} GiB)" if grid > model else f"{n} contacts"
    raise InputError.naming(
        f"{what}: the reconstruction needs about {(model + grid) / GIB:.3g} GiB "
        f"({method} model {model / GIB:.3g} GiB), more than the {limit / GIB:.3g} GiB it may use "
        f"({MEMORY_SHARE:.0%} of the available memory)"
    )


def fit_model(
    points: np.ndarray, normals: np.ndarray, opts: ReconstructOptions, interior: np.ndarray | None
) -> GPISModel | LocalGPIS:
    method = choose_method(len(points), points.shape[1], opts.normals, opts.method)
    check_memory(points, opts, method)
    log.info("GPIS method: %s (%d contacts)", method, len(points))
    if method == "local":
        return fit_local(points, normals if opts.normals else None, opts.hyper)
    return fit(points, normals if opts.normals else None, interior=interior, **vars(opts.hyper))


def reconstruct(
    points: np.ndarray, normals: np.ndarray, opts: ReconstructOptions, progress: Progress | None = None
) -> Reconstruction:
    """Reconstruct a watertight mesh from contacts (positions and unit outward normals, base frame)."""
    opts.check()
    planar = is_planar(points) if opts.planar is None else opts.planar
    interior = np.array(opts.interior) if opts.interior else None
    if not planar:
        model = fit_model(points, normals, opts, interior)
        mesh, _, evaluated = mesh_field(model, points, opts.resolution, opts.support, progress)
        return _with_variance(Reconstruction(mesh, model, evaluated=evaluated), opts)
    plane = fit_plane(points)
    log.info("planar contacts: reconstructing a 2-D profile in the plane with normal %s", np.round(plane.normal, 3))
    p2, n2 = plane.to_plane(points), plane.vectors_to_plane(normals)
    model = fit_model(p2, n2, opts, None if interior is None else plane.to_plane(interior))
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
