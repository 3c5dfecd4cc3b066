"""The study's figure: a metric against the number of contacts, one panel per object, one line per
reconstruction variant (and arm, and plan kind), mean +- standard deviation over seeds."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.ticker import MaxNLocator

from hapticli.io.atomic import atomic_output
from hapticli.study.tables import Group, groups, metric_title

MARKERS = "osD^vP*X"


def _line_label(labels: dict[str, Any], normals: bool, arms: int) -> str:
    text = f"{labels['variant']} ({'normals' if normals else 'no normals'})"
    if arms > 1:
        text += f", {labels['arm']}" + (f" ({labels['sim']})" if labels["sim"] else "")
    return text + (f", plan {labels['plan']}" if labels["plan"] else "")


def _panel(ax: Any, lines: dict[str, list[Group]], metric: str) -> None:
    for i, (label, members) in enumerate(lines.items()):
        members = sorted((g for g in members if g.mean_sd(metric) is not None), key=lambda g: g.labels["contacts"])
        if not members:
            continue
        x = np.array([g.labels["contacts"] for g in members], dtype=float)
        stats = np.array([g.mean_sd(metric) for g in members])
        ax.errorbar(x, stats[:, 0], yerr=stats[:, 1], marker=MARKERS[i % len(MARKERS)], capsize=3, label=label)
    ax.set_xlabel("contacts planned")
    ax.set_ylabel(metric_title(metric))
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.grid(True, alpha=0.3)
    ax.margins(x=0.08, y=0.12)  # markers and error bars stay inside the axes
    ax.set_ylim(bottom=0)


def plot_error_vs_contacts(rows: list[dict[str, Any]], metric: str, path: Path) -> None:
    """One panel per object: `metric` (mean +- sd over seeds) against the contacts planned."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    normals = {r["variant"]: r["normals"] for r in rows}
    arms = len({(r["arm"], r["sim"]) for r in rows})
    panels: dict[str, dict[str, list[Group]]] = {}
    for g in groups(rows):
        label = _line_label(g.labels, normals[g.labels["variant"]], arms)
        panels.setdefault(g.labels["object"], {}).setdefault(label, []).append(g)
    columns = min(3, len(panels))
    rows_n = -(-len(panels) // columns)
    fig, axes = plt.subplots(rows_n, columns, figsize=(5.2 * columns, 4.0 * rows_n), squeeze=False)
    for ax, (obj, lines) in zip(axes.flat, panels.items(), strict=False):
        _panel(ax, lines, metric)
        ax.set_title(obj)
        ax.legend(fontsize=8)
    for ax in axes.flat[len(panels) :]:
        ax.set_visible(False)
    fig.suptitle(f"{metric_title(metric)} against contacts planned (mean +- sd over seeds)")
    fig.tight_layout()
    with atomic_output(path) as tmp:
        fig.savefig(tmp, format=path.suffix[1:], dpi=150, bbox_inches="tight")
    plt.close(fig)
