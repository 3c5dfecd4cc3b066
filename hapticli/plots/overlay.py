"""Overlay figures of reconstruction and reference (like the paper's Figs. 4d and 5d), written as PNG/SVG/PDF.

Three orthographic views, each the two surfaces' sections through (near) the reference's centre over the
reference's projected silhouette, and for planar data the profile in the arm's plane.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import trimesh
from matplotlib.axes import Axes

from hapticli.evaluation.profile import section_polylines
from hapticli.evaluation.result import EvaluationResult
from hapticli.evaluation.sampling import sample_surface
from hapticli.evaluation.support import AXES, AxisPlane, SupportPlane

REFERENCE_STYLE = {"color": "black", "linewidth": 2.0}
RECONSTRUCTION_STYLE = {"color": "tab:orange", "linewidth": 1.6}
SILHOUETTE_SAMPLES = 20_000
SECTION_OFFSET = 0.0037  # of the reference's size, off its centre (see plot_overlay)
SILHOUETTE_LABEL = "reference seen along the view"
MM = 1e3  # meshes are in metres (SI), plots in millimetres like the paper's figures


def _draw_lines(ax: Axes, polylines: Sequence[np.ndarray], label: str, style: dict) -> None:
    for i, line in enumerate(polylines):
        ax.plot(line[:, 0] * MM, line[:, 1] * MM, label=label if i == 0 else None, **style)


def _draw_support(ax: Axes, support: SupportPlane | None, plane: AxisPlane) -> None:
    """An axis-aligned table as a hatched band on its far side, in views that show its axis."""
    if support is None:
        return
    normal = support.half_space.normal
    axis = int(np.argmax(np.abs(normal)))
    if not np.isclose(abs(normal[axis]), 1.0) or axis not in plane.in_plane_axes:
        return
    side = np.sign(normal[axis])
    level = support.half_space.offset * side * MM
    band = support.band * MM
    span = sorted((level + side * band, level - side * max(4 * band, 0.02 * _span(ax))))
    style = {"facecolor": "none", "hatch": "///", "edgecolor": "tab:gray", "linewidth": 0, "label": "support"}
    (ax.axvspan if plane.in_plane_axes.index(axis) == 0 else ax.axhspan)(*span, **style)


def _mm(plane: AxisPlane) -> str:
    return f"{AXES[plane.axis]} = {plane.offset * MM:.4g} mm"


def _span(ax: Axes) -> float:
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    return max(x1 - x0, y1 - y0)


def _view(
    ax: Axes,
    reconstruction: trimesh.Trimesh,
    reference: trimesh.Trimesh,
    plane: AxisPlane,
    silhouette: np.ndarray,
    support: SupportPlane | None,
    title: str,
) -> None:
    h, v = plane.in_plane_axes
    ax.scatter(
        silhouette[:, h] * MM,
        silhouette[:, v] * MM,
        s=0.3,
        color="0.8",
        rasterized=True,
        zorder=0,
        label=SILHOUETTE_LABEL,
    )
    _draw_lines(ax, section_polylines(reference, plane), "reference", REFERENCE_STYLE)
    _draw_lines(ax, section_polylines(reconstruction, plane), "reconstruction", RECONSTRUCTION_STYLE)
    _draw_support(ax, support, plane)
    ax.set_title(title, fontsize=10)
    ax.set_xlabel(f"{AXES[h]} [mm]")
    ax.set_ylabel(f"{AXES[v]} [mm]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, linewidth=0.3)


def plot_overlay(
    reconstruction: trimesh.Trimesh,
    reference: trimesh.Trimesh,
    result: EvaluationResult,
    path: str | os.PathLike[str],
    file_format: str = "png",
) -> None:
    """Write the overlay figure to `path` (png, svg or pdf); `reference` must be in the evaluation frame."""
    settings = result.settings
    # a little off the centre: a section exactly through a face (the stairs' step at half its height) is
    # degenerate, and a shape's faces sit at round fractions of its size far more often than at this one
    centre = reference.bounds.mean(axis=0) + SECTION_OFFSET * np.ptp(reference.bounds, axis=0)
    views = [AxisPlane(2, centre[2]), AxisPlane(1, centre[1]), AxisPlane(0, centre[0])]
    names = ["top", "front", "side"]
    panels = len(views) + (settings.plane is not None)
    fig, axes = plt.subplots(1, panels, figsize=(4.2 * panels, 4.9), constrained_layout=True)
    silhouette = sample_surface(reference, SILHOUETTE_SAMPLES, settings.seed).points
    for ax, plane, name in zip(axes, views, names, strict=False):
        _view(ax, reconstruction, reference, plane, silhouette, settings.support, f"{name}: section {_mm(plane)}")
    if settings.plane is not None:
        text = f"profile in {_mm(settings.plane)}"
        if result.profile is not None:
            p = result.profile
            text += f"\n2-D Chamfer-L1 {p.chamfer_l1 * MM:.3g} mm, Hausdorff {p.hausdorff * MM:.3g} mm"
        _view(axes[-1], reconstruction, reference, settings.plane, silhouette, settings.support, text)
    s = result.surface
    fig.suptitle(
        f"{Path(result.reconstruction.name).name} vs {Path(result.reference.name).name}: "
        f"Chamfer-L1 {s.chamfer_l1 * MM:.3g} mm, "
        f"F-score@{result.fscore_relative.tau * MM:.3g} mm {result.fscore_relative.fscore:.3f}, "
        f"normal consistency {s.normal_consistency:.3f}",
        fontsize=11,
    )
    labelled = {label: handle for ax in axes for handle, label in zip(*ax.get_legend_handles_labels(), strict=True)}
    labelled[SILHOUETTE_LABEL] = plt.Line2D([], [], color="0.8", marker="o", ms=5, ls="none")  # the dots are tiny
    fig.legend(labelled.values(), labelled.keys(), loc="outside lower center", ncol=len(labelled), fontsize=9)
    fig.savefig(path, format=file_format, dpi=120)
    plt.close(fig)
