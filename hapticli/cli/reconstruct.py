"""`hapticli reconstruct`: contacts -> GPIS -> watertight STL/PLY (and the contour picture)."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

import click

from hapticli.cli.common import handle_errors, log, progress_for
from hapticli.cli.options import FiniteFloat, InputFile, Length, Plane, Point, file_metavar
from hapticli.cli.recording import recording_choice, recording_options
from hapticli.errors import InputError
from hapticli.gpis.hyper import Hyper
from hapticli.io.outputs import FIGURE_SUFFIXES, MESH_SUFFIXES, Output, check_outputs
from hapticli.reconstruction_options import ReconstructOptions

if TYPE_CHECKING:
    import trimesh

    from hapticli.reconstruction import Reconstruction


def dataclass_options(cls: type, names: tuple[str, ...]) -> Callable[[Callable], Callable]:
    """Click options for these fields of a dataclass: flag, type, default, help and choices all read from it
    (a length field takes units)."""
    by_name = {f.name: f for f in dataclasses.fields(cls)}

    def add(command: Callable) -> Callable:
        for name in reversed(names):
            f = by_name[name]
            choices = f.metadata["choices"]
            kind = (
                click.Choice(choices)
                if choices
                else int
                if f.type == "int"
                else Length()
                if f.metadata["length"]
                else FiniteFloat()
            )
            command = click.option(
                f.metadata["flag"] or "--" + name.replace("_", "-"),
                name,
                type=kind,
                metavar="N" if kind is int else None,
                default=f.default,
                show_default=f.default is not None,
                help=f.metadata["help"],
            )(command)
        return command

    return add


@click.command()
@click.argument("input_path", metavar="INPUT")
@click.option(
    "-o",
    "--output",
    required=True,
    type=click.Path(dir_okay=False),
    metavar=file_metavar("MESH", MESH_SUFFIXES),
    help="Output mesh: .stl (binary), .ply, .obj or .glb; metres, in the contacts' (the robot base's) frame.",
)
@click.option(
    "--normals/--no-normals",
    default=ReconstructOptions.normals,
    show_default=True,
    help="Use the measured normals (GPIS with gradients), or positions only (the paper's baseline).",
)
@dataclass_options(Hyper, ("kernel",))
@dataclass_options(ReconstructOptions, ("method", "hyper_mode"))
@dataclass_options(Hyper, ("prior", "margin", "length_scale", "value_noise", "normal_noise"))
@click.option(
    "--interior",
    type=Point(),
    multiple=True,
    help="Interior point (f = -1) for --no-normals; repeatable. Default: the contacts' centroid.",
)
@dataclass_options(ReconstructOptions, ("resolution",))
@click.option("--support-plane", "support", type=Plane(), help="Close the surface on a table plane, e.g. 'z=0'.")
@click.option(
    "--planar/--no-planar", default=None, help="Force or forbid the planar (2-D profile) path; default: detect."
)
@dataclass_options(ReconstructOptions, ("depth",))
@click.option(
    "--contour",
    "contour_path",
    type=click.Path(dir_okay=False),
    metavar=file_metavar("FIG", FIGURE_SUFFIXES),
    help="Draw the planar contour, contacts and normals.",
)
@click.option(
    "--reference",
    "reference_path",
    type=InputFile("a reference", dir_okay=False),
    metavar="MESH|SESSION",
    help="The true shape, drawn in the --contour figure: a mesh, or a session with a reference.stl "
    "(default for a session INPUT: its own reference, if it has one).",
)
@click.option("--variance", is_flag=True, help="Write the posterior variance per vertex (needs a .ply output).")
@click.option(
    "--sharp/--no-sharp",
    default=ReconstructOptions.sharp,
    show_default=True,
    help="Sharp edges and corners where contacts show planar faces.",
)
@recording_options
@handle_errors
def reconstruct(
    input_path: str,
    output: str,
    contour_path: str | None,
    reference_path: str | None,
    arm_name: str | None,
    imu_topic: str | None,
    joints_topic: str,
    gravity: str,
    **kw,
) -> None:
    """Reconstruct a watertight mesh from oriented contacts (PLY or CSV; '-' reads CSV from stdin), or from
    a recording (detection runs first; the recording options are detect's)."""
    from hapticli.cli.inputs import load_contacts
    from hapticli.io.mesh_writer import check_mesh_path, save_mesh
    from hapticli.reconstruction import reconstruct as run_reconstruct

    check_outputs(
        [Output("-o", output, MESH_SUFFIXES), Output("--contour", contour_path, FIGURE_SUFFIXES)],
        [input_path, arm_name, reference_path],
    )
    reference = _reference(input_path, reference_path, contour_path)
    fmt = check_mesh_path(output)
    if kw["variance"] and fmt != "ply":
        raise InputError("--variance is written as a vertex property: use a .ply output")
    hyper = Hyper(**{f.name: kw.pop(f.name) for f in dataclasses.fields(Hyper)})
    opts = ReconstructOptions(hyper=hyper, **{**kw, "interior": list(kw["interior"])})
    opts.check()
    contacts = load_contacts(input_path, recording_choice(arm_name, imu_topic, joints_topic, gravity))
    started = time.perf_counter()
    report = progress_for(output)
    report(f"reconstructing from {len(contacts)} contacts ({'with' if opts.normals else 'without'} normals)")
    result = run_reconstruct(contacts.points, contacts.normals, opts, lambda i, n: report(f"grid refinement {i}/{n}"))
    if contour_path and result.contours is None:
        raise InputError("--contour needs planar contacts (all in one plane)")
    save_mesh(output, result.mesh, result.vertex_properties(), result.fit_record())
    if contour_path:
        _draw_contour(contour_path, result, opts.normals, reference)
    log.info("%d grid nodes evaluated, %.2f s", result.evaluated, time.perf_counter() - started)
    click.echo(
        f"{output}: {len(result.mesh.vertices)} vertices, {len(result.mesh.faces)} faces, "
        f"watertight={result.mesh.is_watertight}"
    )


def _reference(input_path: str, reference_path: str | None, contour_path: str | None) -> trimesh.Trimesh | None:
    """The true shape for the contour figure, read before any work: --reference, else a session INPUT's own."""
    if reference_path is not None and contour_path is None:
        raise InputError("--reference is drawn in the --contour figure: give --contour too")
    if contour_path is None:
        return None
    from hapticli.evaluation.reference import load_reference
    from hapticli.session.reader import read_reference_mesh
    from hapticli.session.recording import is_recording_path

    if reference_path is None and input_path != "-" and is_recording_path(input_path):
        reference_path = input_path if read_reference_mesh(input_path) is not None else None
    return load_reference(reference_path).mesh if reference_path is not None else None


def _draw_contour(path: str, result: Reconstruction, normals: bool, reference: trimesh.Trimesh | None) -> None:
    import numpy as np

    from hapticli.meshing.planar import axis_name
    from hapticli.plots.contour import plane_section, plot_contour

    plane = result.plane
    plot_contour(
        path,
        result.contours,
        result.points2d,
        result.normals2d,
        (axis_name(plane.e1), axis_name(plane.e2)),
        f"GPIS {'with' if normals else 'without'} normals, {len(result.points2d)} contacts",
        np.array([plane.origin @ plane.e1, plane.origin @ plane.e2]),
        plane_section(reference, plane) if reference is not None else None,
        normals,
    )
