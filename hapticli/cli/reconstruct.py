"""`hapticli reconstruct`: contacts -> GPIS -> watertight STL/PLY (and the contour picture)."""

from __future__ import annotations

import time

import click
import numpy as np

from hapticli.cli.common import handle_errors, log, progress
from hapticli.cli.inputs import load_contacts
from hapticli.cli.options import Plane, Vector3
from hapticli.errors import InputError
from hapticli.gpis.kernels import KERNELS
from hapticli.gpis.model import PRIORS
from hapticli.io.mesh_writer import check_mesh_path, save_mesh
from hapticli.io.outputs import FIGURE_SUFFIXES, MESH_SUFFIXES, Output, check_outputs
from hapticli.reconstruction import DENSE_LIMIT, METHODS, ReconstructOptions
from hapticli.reconstruction import reconstruct as run_reconstruct


@click.command()
@click.argument("input_path", metavar="INPUT")
@click.option("-o", "--output", required=True, help="Output mesh: .stl (binary) or .ply.")
@click.option(
    "--normals/--no-normals",
    default=True,
    show_default=True,
    help="Use the measured normals (GPIS with gradients), or positions only (the paper's baseline).",
)
@click.option("--kernel", type=click.Choice(KERNELS), default="thin-plate", show_default=True)
@click.option(
    "--method",
    type=click.Choice(METHODS),
    default="auto",
    show_default=True,
    help=f"dense: one exact GP; local: blended local experts (for many contacts); auto: dense up to {DENSE_LIMIT}.",
)
@click.option(
    "--prior",
    type=click.Choice(PRIORS),
    default="sphere",
    show_default=True,
    help="Prior mean: a sphere through the contacts, or zero (the paper's choice).",
)
@click.option(
    "--margin",
    type=float,
    default=1.5,
    show_default=True,
    help="Thin-plate R as a multiple of the largest distance between observations (>= 1.25 is safe).",
)
@click.option("--length-scale", type=float, help="Length scale of matern52/squared-exponential [m].")
@click.option("--value-noise", type=float, default=1e-3, show_default=True, help="Std of contact positions [m].")
@click.option("--normal-noise", type=float, default=0.05, show_default=True, help="Std of each normal component.")
@click.option(
    "--interior",
    type=Vector3(),
    multiple=True,
    help="Interior point (f = -1) for --no-normals; repeatable. Default: the contacts' centroid.",
)
@click.option("--resolution", type=int, default=128, show_default=True, help="Grid cells along the longest side.")
@click.option("--support-plane", "support", type=Plane(), help="Close the surface on a table plane, e.g. 'z=0'.")
@click.option(
    "--planar/--no-planar", default=None, help="Force or forbid the planar (2-D profile) path; default: detect."
)
@click.option("--depth", type=float, help="Extrusion depth of a planar profile [m] (default: half its extent).")
@click.option("--contour", "contour_path", help="Draw the planar contour, contacts and normals (.png or .svg).")
@click.option("--variance", is_flag=True, help="Write the posterior variance per vertex (needs a .ply output).")
@handle_errors
def reconstruct(input_path: str, output: str, contour_path: str | None, **kw) -> None:
    """Reconstruct a watertight mesh from oriented contacts (PLY or CSV; '-' reads CSV from stdin)."""
    check_outputs(
        [Output("-o", output, MESH_SUFFIXES), Output("--contour", contour_path, FIGURE_SUFFIXES)], [input_path]
    )
    fmt = check_mesh_path(output)
    if kw["variance"] and fmt != "ply":
        raise InputError("--variance is written as a vertex property: use a .ply output")
    for name in ("margin", "value_noise", "normal_noise"):
        if kw[name] <= 0:
            raise InputError(f"--{name.replace('_', '-')} must be positive, got {kw[name]}")
    if kw["depth"] is not None and kw["depth"] <= 0:
        raise InputError(f"--depth must be positive, got {kw['depth']}")
    contacts = load_contacts(input_path)
    opts = ReconstructOptions(**{**kw, "interior": list(kw["interior"])})
    started = time.perf_counter()
    progress(f"reconstructing from {len(contacts)} contacts ({'with' if opts.normals else 'without'} normals)")
    result = run_reconstruct(
        contacts.points, contacts.normals, opts, lambda i, n: progress(f"  grid refinement {i}/{n}")
    )
    if contour_path and result.contours is None:
        raise InputError("--contour needs planar contacts (all in one plane)")
    save_mesh(output, result.mesh, {"variance": result.variance} if result.variance is not None else None)
    if contour_path:
        from hapticli.meshing.planar import axis_name
        from hapticli.plots.contour import plot_contour

        plot_contour(
            contour_path,
            result.contours,
            result.points2d,
            result.normals2d,
            (axis_name(result.plane.e1), axis_name(result.plane.e2)),
            f"GPIS {'with' if opts.normals else 'without'} normals, {len(contacts)} contacts",
            np.array([result.plane.origin @ result.plane.e1, result.plane.origin @ result.plane.e2]),
        )
    log.info("%d grid nodes evaluated, %.2f s", result.evaluated, time.perf_counter() - started)
    click.echo(
        f"{output}: {len(result.mesh.vertices)} vertices, {len(result.mesh.faces)} faces, "
        f"watertight={result.mesh.is_watertight}"
    )
