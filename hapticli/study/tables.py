"""A study's rows (one per cell: labels, detection counts, timings, every field of `evaluate --json`),
written as CSV and JSON lines, and its summary: mean +- standard deviation over seeds per group."""

from __future__ import annotations

import csv
import io
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hapticli.io.atomic import atomic_output
from hapticli.study.runner import StudyRun
from hapticli.study.stages import contacts_name, mesh_name, session_name

GROUP = ("object", "arm", "sim", "plan", "contacts", "nested_in", "variant")  # a summary row: all but the seed


def _flat(data: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in data.items():
        if isinstance(value, dict):
            out |= _flat(value, f"{prefix}{key}.")
        else:
            out[f"{prefix}{key}"] = value
    return out


def study_rows(run: StudyRun) -> list[dict[str, Any]]:
    """One row per cell, in the study's order; a failed cell has its error and no metrics."""
    rows = []
    for cell in run.cells:
        task = cell.score
        row = cell.labels | {"normals": task.reconstruct["normals"]}
        row |= {
            "session_file": session_name(task.contacts.session),
            "contacts_file": contacts_name(task.contacts),
            "mesh_file": mesh_name(task),
        }
        if cell.id in run.errors:
            rows.append(row | {"status": "failed", "error": run.errors[cell.id]})
            continue
        scores = run.scores[cell.id]
        row |= {"status": "ok", "error": ""}
        row |= scores["detection"] | scores["session"] | scores["timings"] | _flat(scores["evaluation"])
        rows.append(row)
    return rows


def _columns(rows: list[dict[str, Any]]) -> list[str]:
    columns: dict[str, None] = {}
    for row in rows:
        columns.update(dict.fromkeys(row))
    return list(columns)


def write_rows(rows: list[dict[str, Any]], folder: Path) -> list[Path]:
    """rows.csv (lists as JSON text, missing values empty) and rows.jsonl."""
    columns = _columns(rows)
    text = io.StringIO()
    writer = csv.DictWriter(text, columns, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: json.dumps(v) if isinstance(v, list) else ("" if v is None else v) for k, v in row.items()})
    paths = [folder / "rows.csv", folder / "rows.jsonl"]
    with atomic_output(paths[0]) as tmp:
        tmp.write_text(text.getvalue())
    with atomic_output(paths[1]) as tmp:
        tmp.write_text("".join(json.dumps(row) + "\n" for row in rows))
    return paths


def metric_unit(name: str) -> tuple[float, str]:
    """Scale and unit a metric is shown in: lengths in mm, squared lengths in mm^2, volumes in cm^3."""
    field = name.split(".")[-1]
    if field.startswith("normal") or field in ("precision", "recall", "fscore", "iou"):
        return 1.0, ""
    if field.endswith("_volume"):
        return 1e6, "cm^3"
    if "squared" in field or field == "chamfer_l2":
        return 1e6, "mm^2"
    return 1e3, "mm"


READABLE_GROUPS = {"surface": "3-D", "profile": "profile", "fscore_relative": "relative"}
READABLE_FIELDS = {
    "chamfer_l1": "Chamfer-L1",
    "chamfer_l2": "Chamfer-L2",
    "hausdorff": "Hausdorff",
    "fscore": "F-score",
    "iou": "volumetric IoU",
}


def metric_label(name: str) -> str:
    """The column name with its unit: 'surface.chamfer_l1 [mm]'."""
    unit = metric_unit(name)[1]
    return f"{name} [{unit}]" if unit else name


def metric_title(name: str) -> str:
    """A reader's name of a metric with its unit: '3-D Chamfer-L1 [mm]'."""
    group, field = name.split(".")
    words = [READABLE_GROUPS.get(group, ""), READABLE_FIELDS.get(field, field.replace("_", " "))]
    unit = metric_unit(name)[1]
    return " ".join(w for w in words if w) + (f" [{unit}]" if unit else "")


@dataclass
class Group:
    """The cells of one summary row: the same everything but the seed."""

    labels: dict[str, Any]
    rows: list[dict[str, Any]]  # the cells that succeeded
    failed: int

    def values(self, metric: str) -> np.ndarray:
        """The metric over the seeds, in its display unit (cells where it is undefined left out)."""
        scale = metric_unit(metric)[0]
        return np.array([r[metric] for r in self.rows if r.get(metric) is not None], dtype=float) * scale

    def mean_sd(self, metric: str) -> tuple[float, float] | None:
        v = self.values(metric)
        return (float(v.mean()), float(v.std())) if len(v) else None

    @property
    def detected(self) -> float:
        return float(np.mean([r["detected"] for r in self.rows])) if self.rows else float("nan")


def groups(rows: list[dict[str, Any]]) -> list[Group]:
    """Summary groups in the order their first cell appears."""
    out: dict[tuple, Group] = {}
    for row in rows:
        key = tuple(row[k] for k in GROUP)
        group = out.setdefault(key, Group({k: row[k] for k in GROUP}, [], 0))
        if row["status"] == "ok":
            group.rows.append(row)
        else:
            group.failed += 1
    return list(out.values())


def mean_sd_text(value: tuple[float, float] | None) -> str:
    return "n/a" if value is None else f"{value[0]:.3g} +- {value[1]:.2g}"


def contacts_text(labels: dict[str, Any]) -> str:
    """The planned count, starred when it was scored inside a larger session."""
    return f"{labels['contacts']}{'' if labels['nested_in'] is None else '*'}"


def summary_markdown(rows: list[dict[str, Any]], metrics: tuple[str, ...]) -> str:
    """The summary table (markdown): mean +- sd over seeds per group, then the failed cells."""
    head = ["object", "arm", "plan", "contacts", "variant", "seeds", "detected", *map(metric_label, metrics)]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for g in groups(rows):
        seeds = f"{len(g.rows)}" + (f" ({g.failed} failed)" if g.failed else "")
        arm = g.labels["arm"] + (f" ({g.labels['sim']})" if g.labels["sim"] else "")
        cells = [g.labels["object"], arm, g.labels["plan"] or "spread", contacts_text(g.labels)]
        cells += [g.labels["variant"], seeds, f"{g.detected:.1f}" if g.rows else "n/a"]
        cells += [mean_sd_text(g.mean_sd(m)) for m in metrics]
        lines.append("| " + " | ".join(map(str, cells)) + " |")
    if any(r["nested_in"] is not None for r in rows):
        lines += ["", "\\* scored on the rays of the smaller spread plan within the larger sessions (nested)."]
    failed = [r for r in rows if r["status"] != "ok"]
    lines += ["", f"{len(failed)} of {len(rows)} cells failed" + (":" if failed else ".")]
    lines += [f"- {r['cell']}: {r['error']}" for r in failed]
    return "\n".join(lines) + "\n"


def write_summary(rows: list[dict[str, Any]], metrics: tuple[str, ...], folder: Path) -> list[Path]:
    """summary.md and summary.csv (mean and sd columns per metric)."""
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(
        [*GROUP, "seeds", "failed", "detected", *(f"{metric_label(m)} {s}" for m in metrics for s in ("mean", "sd"))]
    )
    for g in groups(rows):
        stats = [g.mean_sd(m) or (None, None) for m in metrics]
        writer.writerow(
            [*("" if v is None else v for v in g.labels.values()), len(g.rows), g.failed, g.detected]
            + [v for pair in stats for v in pair]
        )
    paths = [folder / "summary.md", folder / "summary.csv"]
    with atomic_output(paths[0]) as tmp:
        tmp.write_text(summary_markdown(rows, metrics))
    with atomic_output(paths[1]) as tmp:
        tmp.write_text(text.getvalue())
    return paths
