"""The reconstruct workflow: contacts -> GPIS (with or without normals) -> watertight mesh.

Chooses the planar path (2-D GPIS, marching squares, extruded contour) when every contact lies in one
plane, else the 3-D path (marching cubes). Library code: no files, no printing; the CLI calls it.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import psutil
import trimesh

from hapticli.errors import InputError
from hapticli.forked import Pending
from hapticli.gpis.hyper import Hyper, check_choice
from hapticli.gpis.local import LocalGPIS, fit_local
from hapticli.gpis.model import GPISModel, dense_bytes, fit, loo_value_residuals
from hapticli.gpis.select import NoiseSelection, with_selected_noise
from hapticli.memory import GIB, MEMORY_SHARE, memory_limit
from hapticli.meshing.faces import ContactFaces, contact_faces
from hapticli.meshing.grid import Grid, Progress
from hapticli.meshing.planar import Plane, contour_field, extrude, fit_plane, is_planar
from hapticli.meshing.sharp import sharpen
from hapticli.meshing.surface import HalfSpace, box_around, mesh_field
from hapticli.reconstruction_options import DENSE_LIMIT, METHODS, ReconstructOptions

log = logging.getLogger(__name__)

# measured (fit_local on 10^4 contacts of a sphere, the stairs, the mustard bottle, the cracker box): 39-63 kB
# of expert factors per contact; grid: sample_near_surface + marching cubes peaked at 22-23 B per node
LOCAL_BYTES_PER_CONTACT = 80_000
GRID_BYTES_PER_NODE = 32
# planar faces for sharp features (measured on issue 14's shapes: 5 deg and 1 mm at 0.15 m sharpened the box
# to its sampling floor; 10 deg and 2 mm already flattened the mustard bottle's curved sides)
FACE_ANGLE = np.radians(5.0)
FACE_TOLERANCE = 0.005  # of the contacts' diameter
OUTLIER_SIGMAS, OUTLIER_FLOOR, OUTLIER_SHARE, OUTLIER_MIN_CONTACTS = 6.0, 0.05, 0.05, 80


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
    hyper: Hyper | None = None  # the values the model was fitted with
    noise: NoiseSelection | None = None  # what hyper_mode 'auto' learned (None: fixed)
    outliers: np.ndarray = field(default_factory=lambda: np.empty(0, int))  # indices of dropped contacts

    def vertex_properties(self) -> dict[str, np.ndarray] | None:
        """The per-vertex values a mesh file should carry with the mesh (the posterior variance), or None."""
        return {"variance": self.variance} if self.variance is not None else None

    def fit_record(self) -> dict[str, Any]:
        """What the model was fitted with, as plain data: the hyperparameters (after hyper_mode 'auto' chose
        the noise), what the selection learned (None where the values were fixed) and how many contacts the
        outlier test dropped."""
        return {
            "hyper": dataclasses.asdict(self.hyper) if self.hyper is not None else None,
            "learned": self.noise.as_dict() if self.noise is not None else None,
            "outliers": len(self.outliers),
        }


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


def choose_hyper(
    points: np.ndarray, normals: np.ndarray, opts: ReconstructOptions
) -> tuple[Hyper, NoiseSelection | None]:
    """The hyperparameters to fit with: as given, or (hyper_mode 'auto', with normals) the noise learned."""
    if opts.hyper_mode == "fixed" or not opts.normals:
        log.info("GPIS hyperparameters (fixed): %s", opts.hyper)
        return opts.hyper, None
    hyper, noise = with_selected_noise(points, normals, opts.hyper)
    log.info(
        "noise from the contacts (marginal likelihood of %d): positions %.3g, normal components %.3g%s",
        noise.contacts,
        noise.value_noise,
        noise.normal_noise,
        f" ({noise.note})" if noise.note else "",
    )
    log.info("GPIS hyperparameters (fitted with): %s", hyper)
    return hyper, noise


def fit_model(
    points: np.ndarray,
    normals: np.ndarray,
    opts: ReconstructOptions,
    interior: np.ndarray | None,
    hyper: Hyper | None = None,
    residuals: bool = False,
) -> GPISModel | LocalGPIS:
    """The GPIS of the contacts, dense or local experts (`hyper`: instead of opts.hyper; `residuals`: local
    experts also compute the outlier test's residuals, and keep their factors only for opts.variance)."""
    hyper = opts.hyper if hyper is None else hyper
    method = choose_method(len(points), points.shape[1], opts.normals, opts.method)
    check_memory(points, opts, method)
    log.info("GPIS method: %s (%d contacts)", method, len(points))
    if method == "local":
        return fit_local(points, normals if opts.normals else None, hyper, residuals=residuals, variance=opts.variance)
    return fit(points, normals if opts.normals else None, interior=interior, **vars(hyper))


def fit_robust(
    points: np.ndarray, normals: np.ndarray, opts: ReconstructOptions, interior: np.ndarray | None, hyper: Hyper
) -> tuple[GPISModel | LocalGPIS, np.ndarray]:
    """The fit, with outlying contacts (a false make) dropped and the rest refitted: a contact whose
    leave-one-out residual (how far the other contacts put the surface from it) exceeds OUTLIER_SIGMAS
    robust standard deviations of all residuals, and OUTLIER_FLOOR of the size plus 3 x the position
    noise; a dropped contact that the refitted surface passes within that limit is taken back. Fits with
    normals of at least OUTLIER_MIN_CONTACTS only (where the rest can speak for a contact), at most
    OUTLIER_SHARE of them; local experts judge the contacts of their own leaf. Returns the model and the
    dropped contacts' indices."""
    test = opts.normals and len(points) >= OUTLIER_MIN_CONTACTS
    model = fit_model(points, normals, opts, interior, hyper, residuals=test)
    if not test:
        return model, np.empty(0, int)
    r = np.abs(model.residuals if isinstance(model, LocalGPIS) else loo_value_residuals(model))
    spread = 1.4826 * float(np.median(r))
    size = model.frame.scale  # the contacts' diameter (model_frame)
    limit = max(OUTLIER_SIGMAS * spread, OUTLIER_FLOOR * size + 3.0 * hyper.value_noise)
    worst = np.argsort(-r)[: int(OUTLIER_SHARE * len(points))]
    dropped = np.sort(worst[r[worst] > limit])
    if not len(dropped):
        return model, dropped
    model = fit_model(np.delete(points, dropped, 0), np.delete(normals, dropped, 0), opts, interior, hyper)
    masked = np.abs(model(points[dropped])) <= limit  # a good contact that an outlier next to it had pulled
    if masked.any():
        dropped = dropped[~masked]
        model = fit_model(np.delete(points, dropped, 0), np.delete(normals, dropped, 0), opts, interior, hyper)
    log.warning("dropped %d outlying contact(s) (leave-one-out residual > %.3g): %s", len(dropped), limit, dropped)
    return model, dropped


def find_faces(points: np.ndarray, normals: np.ndarray, size: float) -> ContactFaces:
    """The contacts' planar faces for sharp features (meshing/faces.py): faces agree on their normals within
    FACE_ANGLE and on their plane within FACE_TOLERANCE of the size. Fixed, not from the learned noise:
    the likelihood's noise also absorbs where the smooth prior misfits a box, which would hide its faces."""
    return contact_faces(points, normals, FACE_ANGLE, FACE_TOLERANCE * size)


def reconstruct(
    points: np.ndarray, normals: np.ndarray, opts: ReconstructOptions, progress: Progress | None = None
) -> Reconstruction:
    """Reconstruct a watertight mesh from contacts (positions and unit outward normals, base frame)."""
    opts.check()
    planar = is_planar(points) if opts.planar is None else opts.planar
    interior = np.array(opts.interior) if opts.interior else None
    if not planar:
        hyper, noise = choose_hyper(points, normals, opts)
        model, dropped = fit_robust(points, normals, opts, interior, hyper)
        kept = np.setdiff1d(np.arange(len(points)), dropped)
        p, n = points[kept], normals[kept]
        sharp = opts.sharp and opts.normals
        # the faces need the contacts alone: a forked child finds them while the field is meshed here
        with Pending(find_faces, p, n, model.frame.scale) if sharp else contextlib.nullcontext() as faces:
            mesh, _, evaluated = mesh_field(model, p, opts.resolution, opts.support, progress)
            if faces is not None:
                mesh, moved = sharpen(mesh, p, n, faces.result())
                log.info("sharp features: %d vertices moved onto planar faces", moved)
        rec = Reconstruction(mesh, model, evaluated=evaluated, hyper=hyper, noise=noise, outliers=dropped)
        return _with_variance(rec, opts)
    plane = fit_plane(points)
    log.info("planar contacts: reconstructing a 2-D profile in the plane with normal %s", np.round(plane.normal, 3))
    p2, n2 = plane.to_plane(points), plane.vectors_to_plane(normals)
    hyper, noise = choose_hyper(p2, n2, opts)
    model, dropped = fit_robust(p2, n2, opts, None if interior is None else plane.to_plane(interior), hyper)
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
    rec = Reconstruction(mesh, model, plane, contours, p2, n2, hyper=hyper, noise=noise, outliers=dropped)
    return _with_variance(rec, opts)


def _with_variance(rec: Reconstruction, opts: ReconstructOptions) -> Reconstruction:
    if opts.variance:
        x = rec.mesh.vertices if rec.plane is None else rec.plane.to_plane(rec.mesh.vertices)
        _, rec.variance = rec.model(x, var=True)
    return rec
