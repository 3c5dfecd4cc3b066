"""`hapticli evaluate MESH REFERENCE`: score a reconstruction against the true shape."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

import click

from hapticli.cli.common import handle_errors, log, progress
from hapticli.cli.options import InputFile, Length, Plane, file_metavar
from hapticli.config.values import parse_fraction
from hapticli.errors import InputError
from hapticli.io.outputs import FIGURE_SUFFIXES, Output, check_outputs

if TYPE_CHECKING:  # the evaluation and its numerical stack are imported when the command runs
    import numpy as np
    import trimesh

    from hapticli.evaluation.reference import Reference
    from hapticli.evaluation.result import EvaluationResult
    from hapticli.evaluation.support import AxisPlane
    from hapticli.meshing.surface import HalfSpace

ERROR_MESH_SUFFIXES = (".ply",)  # STL cannot hold colours


def parse_transform(text: str) -> np.ndarray:
    """A 4x4 from a .npy or whitespace text file, or from 16 comma-separated numbers (row-major)."""
    import numpy as np

    from hapticli.evaluation.evaluate import check_transform

    path = Path(text)
    if path.is_file():
        try:
            matrix = np.load(path) if path.suffix == ".npy" else np.loadtxt(path, delimiter=None)
        except (OSError, ValueError) as exc:
            raise InputError(f"--reference-transform: cannot read {path} ({exc})") from exc
    else:
        try:
            numbers = [float(v) for v in text.split(",")]
        except ValueError:
            raise InputError(
                f"--reference-transform: {text!r} is neither a file nor 16 comma-separated numbers"
            ) from None
        if len(numbers) != 16:
            raise InputError(f"--reference-transform: expected 16 numbers, got {len(numbers)}")
        matrix = np.array(numbers).reshape(4, 4)
    return check_transform(matrix)


@click.command("evaluate")
@click.argument("mesh", type=InputFile("a mesh", dir_okay=False, path_type=Path))
@click.argument("reference", type=InputFile("a reference", path_type=Path))
@click.option(
    "--samples",
    type=click.IntRange(min=1),
    metavar="N",
    default=100_000,
    show_default=True,
    help="Surface samples on each mesh.",
)
@click.option(
    "--seed", type=click.IntRange(min=0), metavar="N", default=0, show_default=True, help="Seed of the sampling."
)
@click.option("--tau", type=Length(min=0, min_open=True), help="Absolute F-score threshold (default: --tau-relative).")
@click.option(
    "--tau-relative",
    "tau_rel_text",
    metavar="FRACTION",
    default="1%",
    show_default=True,
    help="F-score threshold as a fraction of the reference's longest side.",
)
@click.option(
    "--support-plane",
    type=Plane(),
    help="Table the object rests on, 'z=0' or 'nx,ny,nz,d': reference on or below it is not scored "
    "(default for a session: its table, z=0).",
)
@click.option(
    "--support-band",
    "band",
    type=Length(min=0),
    default="1mm",
    show_default=True,
    help="Thickness above the support plane that also counts as untouchable.",
)
@click.option(
    "--reference-transform",
    "transform_text",
    metavar="T.npy|T.txt|16 NUMBERS",
    help="4x4 reference -> mesh frame: a .npy/.txt file or 16 comma-separated numbers.",
)
@click.option(
    "--plane",
    "section_plane",
    type=Plane(),
    help="Section plane for 2-D profile metrics, e.g. 'y=0' (default for a planar session: the arm's).",
)
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object instead of the table.")
@click.option(
    "--plot", type=click.Path(path_type=Path), metavar=file_metavar("FIG", FIGURE_SUFFIXES), help="Overlay figure."
)
@click.option(
    "--error-mesh",
    type=click.Path(path_type=Path),
    metavar=file_metavar("ERRORS", ERROR_MESH_SUFFIXES),
    help="PLY of MESH coloured by distance to the reference (and a 'distance' vertex property).",
)
@handle_errors
def cmd(
    mesh: Path,
    reference: Path,
    samples: int,
    seed: int,
    tau: float | None,
    tau_rel_text: str,
    support_plane: HalfSpace | None,
    band: float,
    transform_text: str | None,
    section_plane: HalfSpace | None,
    as_json: bool,
    plot: Path | None,
    error_mesh: Path | None,
) -> None:
    """Score MESH against REFERENCE (a mesh file, or a session with a reference.stl attachment).

    Chamfer-L1/L2, normal consistency and IoU as Occupancy Networks define them, F-score, sample-based
    Hausdorff, and 2-D profile metrics in --plane. Distances are in mesh units (metres by convention).
    """
    from hapticli.evaluation.evaluate import evaluate_meshes, place_reference
    from hapticli.evaluation.reference import load_reference
    from hapticli.evaluation.report import format_table
    from hapticli.evaluation.result import EvaluationSettings
    from hapticli.evaluation.support import AxisPlane, SupportPlane
    from hapticli.io.meshes import load_mesh, read_fit

    tau_relative = parse_fraction(tau_rel_text, "--tau-relative")
    transform = parse_transform(transform_text) if transform_text is not None else None
    plane = AxisPlane.from_half_space(section_plane) if section_plane is not None else None
    check_outputs(
        [Output("--plot", plot, FIGURE_SUFFIXES), Output("--error-mesh", error_mesh, ERROR_MESH_SUFFIXES)],
        [mesh, reference],
    )

    reconstruction = load_mesh(mesh)
    ref = load_reference(reference)
    support_plane, plane = _session_defaults(ref, reference, support_plane, plane)
    settings = EvaluationSettings(
        samples=samples,
        seed=seed,
        tau=tau,
        tau_relative=tau_relative,
        support=SupportPlane(support_plane, band) if support_plane is not None else None,
        reference_transform=transform,
        plane=plane,
    )
    progress(f"{mesh}: evaluating against {reference} ({samples} samples each)")
    result = evaluate_meshes(reconstruction, ref.mesh, settings, names=(str(mesh), str(reference)))
    for warning in result.warnings:
        log.warning(warning)
    _write_figures(reconstruction, place_reference(ref.mesh, settings.reference_transform), result, plot, error_mesh)
    fit = read_fit(mesh)
    if as_json:
        click.echo(json.dumps(result.to_dict() | {"fit": fit}, indent=2))
    else:
        click.echo(format_table(result) + (f"\n{fit_text(fit)}" if fit is not None else ""))


def fit_text(fit: dict) -> str:
    """The table's line for what a hapticli PLY says its model was fitted with (io.meshes.read_fit's)."""
    hyper, learned = fit["hyper"], fit["learned"]
    how = f"learned from {learned['contacts']} contacts" if learned is not None else "fixed"
    return (
        f"fitted with:    {hyper['kernel']} kernel, margin {hyper['margin']:g}, value noise "
        f"{hyper['value_noise']:.3g} m, normal noise {hyper['normal_noise']:.3g} ({how}); "
        f"{fit['outliers']} outlying contact(s) dropped"
    )


def _session_defaults(
    ref: Reference, reference: Path, support_plane: HalfSpace | None, plane: AxisPlane | None
) -> tuple[HalfSpace | None, AxisPlane | None]:
    """The support and profile planes not given: a session's table and its planar arm's plane."""
    if ref.table is not None and support_plane is None:
        support_plane = ref.table
        progress(f"{reference}: support plane z=0, the session's table (give --support-plane to override)")
    if plane is None and ref.arm_plane is not None:
        plane = ref.arm_plane
        progress(f"{reference}: profile plane {plane}, the session's planar arm (give --plane to override)")
    return support_plane, plane


def _write_figures(
    reconstruction: trimesh.Trimesh,
    placed: trimesh.Trimesh,
    result: EvaluationResult,
    plot: Path | None,
    error_mesh: Path | None,
) -> None:
    """The overlay figure and the error-coloured mesh, when asked for."""
    from hapticli.evaluation.error_mesh import COLORMAP, coloured_error_mesh, vertex_distances
    from hapticli.io.atomic import atomic_output
    from hapticli.io.mesh_writer import save_mesh

    if plot is not None:
        from hapticli.plots.overlay import plot_overlay  # matplotlib only when a figure is asked for

        with atomic_output(plot) as tmp:
            plot_overlay(reconstruction, placed, result, tmp, plot.suffix.lower()[1:])
        progress(f"{plot}: overlay figure")
    if error_mesh is not None:
        distances = vertex_distances(reconstruction, placed)
        coloured, top = coloured_error_mesh(reconstruction, distances)
        save_mesh(error_mesh, coloured, {"distance": distances})
        progress(f"{error_mesh}: error mesh ({COLORMAP} colours 0 .. {top:.4g}, vertex property 'distance')")
