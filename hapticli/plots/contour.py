"""The planar reconstruction: contour, contacts and their normals, in the contacts' plane."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from hapticli.io.atomic import atomic_output


def plot_contour(
    path: str | Path,
    contours: list[np.ndarray],
    points: np.ndarray,
    normals: np.ndarray,
    axes: tuple[str, str] = ("u", "v"),
    title: str = "",
    origin: np.ndarray | None = None,
) -> None:
    """Write a PNG or SVG (by suffix) of the contour with the contacts and their normals (mm).

    `origin` (2,) is added to every in-plane coordinate, so that axes read as base-frame positions."""
    shift = np.zeros(2) if origin is None else np.asarray(origin)
    contours = [c + shift for c in contours]
    points = points + shift
    fmt = Path(path).suffix.lower().lstrip(".")
    fig, ax = plt.subplots(figsize=(6, 5), dpi=150)
    for i, c in enumerate(contours):
        ring = np.vstack([c, c[:1]]) * 1e3
        ax.plot(
            ring[:, 0], ring[:, 1], "-", color="tab:blue", lw=1.5, label="reconstructed contour" if i == 0 else None
        )
    p = points * 1e3
    ax.plot(p[:, 0], p[:, 1], "o", color="tab:red", ms=4, label="contacts")
    arrow = 0.08 * float(np.ptp(np.vstack(contours), axis=0).max()) * 1e3
    ax.quiver(
        p[:, 0],
        p[:, 1],
        normals[:, 0],
        normals[:, 1],
        color="tab:red",
        angles="xy",
        scale_units="xy",
        scale=1 / arrow,
        width=0.004,
        label="measured normals",
    )
    ax.set_aspect("equal")
    ax.set_xlabel(f"{axes[0]} [mm] (in the contacts' plane)")
    ax.set_ylabel(f"{axes[1]} [mm]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title or "GPIS contour")
    fig.tight_layout()
    with atomic_output(path) as tmp:
        fig.savefig(tmp, format=fmt)
    plt.close(fig)
