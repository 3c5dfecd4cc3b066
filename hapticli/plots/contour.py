"""The planar reconstruction: contour, contacts and their normals in the contacts' plane, over the true
profile when it is known. Millimetres, one figure size, nothing clipped (the axes hold every arrow tip)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import trimesh
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from hapticli.io.atomic import atomic_output
from hapticli.meshing.planar import Plane

FIGSIZE = (6.5, 5.0)  # inches
MM = 1e3  # coordinates are metres, the figure millimetres
ARROW = 0.08  # normal arrows' length as a share of the contour's extent
REFERENCE_STYLE = {"color": "black", "lw": 2.0, "label": "true profile"}
CONTOUR_STYLE = {"color": "tab:blue", "lw": 1.5, "label": "reconstructed contour"}
CONTACT_STYLE = {"color": "tab:red", "marker": "o", "ms": 4, "ls": "none", "label": "contacts"}


def plane_section(mesh: trimesh.Trimesh, plane: Plane) -> list[np.ndarray]:
    """The mesh's cut by the contacts' plane as polylines (K, 2) of base-frame coordinates along e1, e2
    (as plot_contour's axes read), metres."""
    path = mesh.section(plane_normal=plane.normal, plane_origin=plane.origin)
    if path is None:
        return []
    return [np.column_stack([line @ plane.e1, line @ plane.e2]) for line in path.discrete if len(line) >= 2]


def plot_contour(path: str | Path, *args: Any, **kwargs: Any) -> None:
    """Write contour_figure(*args, **kwargs) as a PNG, SVG or PDF (by suffix)."""
    fig = contour_figure(*args, **kwargs)
    with atomic_output(path) as tmp:
        fig.savefig(tmp, format=Path(path).suffix.lower().lstrip("."), dpi=150)
    plt.close(fig)


def contour_figure(
    contours: list[np.ndarray],
    points: np.ndarray,
    normals: np.ndarray,
    axes: tuple[str, str] = ("u", "v"),
    title: str = "",
    origin: np.ndarray | None = None,
    reference: list[np.ndarray] | None = None,
    normals_used: bool = True,
) -> Figure:
    """The contours (each (K, 2)) with the contacts (N, 2) and their normals (N, 2), in plane coordinates,
    metres.

    `origin` (2,) is added to every in-plane coordinate, so that axes read as base-frame positions;
    `reference`: the true profile in those base-frame coordinates (plane_section), drawn beneath;
    `normals_used`: whether the reconstruction used the normals (the legend says so when not)."""
    shift = np.zeros(2) if origin is None else np.asarray(origin)
    rings = [(np.vstack([c, c[:1]]) + shift) * MM for c in contours]
    p = (points + shift) * MM
    extent = float(np.ptp(np.vstack([*rings, p]), axis=0).max())
    fig, ax = plt.subplots(figsize=FIGSIZE, layout="constrained")
    _lines(ax, [line * MM for line in reference or []], REFERENCE_STYLE)
    _lines(ax, rings, CONTOUR_STYLE)
    ax.plot(p[:, 0], p[:, 1], **CONTACT_STYLE)
    d = ARROW * extent * normals
    ax.quiver(p[:, 0], p[:, 1], d[:, 0], d[:, 1], color="tab:red", angles="xy", scale_units="xy", scale=1, width=0.004)
    ax.update_datalim(p + d)  # quiver does not count its arrows' tips in the data limits
    ax.autoscale_view()
    ax.margins(0.06)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel(f"{axes[0]} [mm] (in the contacts' plane)")
    ax.set_ylabel(f"{axes[1]} [mm]")
    ax.grid(True, alpha=0.3)
    label = "measured normals" + ("" if normals_used else " (not used)")
    arrow = plt.Line2D([], [], color="tab:red", marker=r"$\rightarrow$", ms=14, ls="none", label=label)
    handles = [*ax.get_legend_handles_labels()[0], arrow]  # below the axes: "best" does not see the arrows
    fig.legend(handles=handles, loc="outside lower center", ncol=len(handles), fontsize=8, frameon=False)
    ax.set_title(title or "GPIS contour")
    return fig


def _lines(ax: Axes, lines: list[np.ndarray], style: dict) -> None:
    """Polylines (K, 2) in one style, named once in the legend."""
    for i, line in enumerate(lines):
        ax.plot(line[:, 0], line[:, 1], **{**style, "label": style["label"] if i == 0 else None})
