"""The human-readable table of an evaluation, with the convention of every number next to it."""

from __future__ import annotations

from hapticli.evaluation.metrics import FScore
from hapticli.evaluation.result import EvaluationResult
from hapticli.evaluation.volume import METHOD as IOU_METHOD


def _fscore_rows(label: str, score: FScore) -> list[tuple[str, str, str]]:
    return [
        (f"F-score {label}", f"{score.fscore:.4f}", f"tau = {score.tau:.4g}; 2PR/(P+R)"),
        ("  precision", f"{score.precision:.4f}", "reconstruction samples within tau of the reference"),
        ("  recall", f"{score.recall:.4f}", "reference samples within tau of the reconstruction"),
    ]


def format_table(result: EvaluationResult) -> str:
    """Metric | value | convention, then what was compared and with which parameters."""
    s, settings = result.surface, result.settings
    rows: list[tuple[str, str, str]] = [
        ("Chamfer-L1", f"{s.chamfer_l1:.6g}", "Occupancy Networks: (accuracy + completeness) / 2"),
        ("  accuracy", f"{s.accuracy:.6g}", "mean NN distance reconstruction -> reference"),
        ("  completeness", f"{s.completeness:.6g}", "mean NN distance reference -> reconstruction"),
        ("Chamfer-L2", f"{s.chamfer_l2:.6g}", "Occupancy Networks: mean squared distances, halved sum"),
        ("normal consistency", f"{s.normal_consistency:.4f}", "mean |n . n_nn| both ways, halved sum"),
        ("Hausdorff", f"{s.hausdorff:.6g}", "sample-based: max NN distance over both directions"),
        ("  rec -> ref", f"{s.hausdorff_accuracy:.6g}", "directed"),
        ("  ref -> rec", f"{s.hausdorff_completeness:.6g}", "directed"),
    ]
    if result.fscore_absolute is not None:
        rows += _fscore_rows("(absolute)", result.fscore_absolute)
    rows += _fscore_rows(f"({settings.tau_relative:.3g} of longest side)", result.fscore_relative)
    if result.volume.iou is not None:
        rows.append(("volumetric IoU", f"{result.volume.iou:.4f}", IOU_METHOD))
    else:
        rows.append(("volumetric IoU", "n/a", str(result.volume.reason)))
    if result.profile is not None:
        p = result.profile
        rows += [
            (f"profile {p.plane} Chamfer-L1", f"{p.chamfer_l1:.6g}", "2-D, (accuracy + completeness) / 2"),
            ("  accuracy", f"{p.accuracy:.6g}", "mean distance reconstructed contour -> reference section"),
            ("  completeness", f"{p.completeness:.6g}", "mean distance reference section -> contour"),
            (
                f"profile {p.plane} Chamfer-L2",
                f"{p.chamfer_l2:.6g}",
                "2-D, mean squared distances, halved sum",
            ),
            (f"profile {p.plane} Hausdorff", f"{p.hausdorff:.6g}", "2-D, exact point-to-segment, both ways"),
        ]
    elif result.profile_reason:
        rows.append((f"profile {settings.plane}", "n/a", result.profile_reason))

    width = [max(len(r[i]) for r in rows) for i in range(2)]
    lines = [f"{name:<{width[0]}}  {value:>{width[1]}}  {note}" for name, value, note in rows]
    support = "none" if settings.support is None else str(settings.support)
    lines += [
        "",
        f"reconstruction: {result.reconstruction.name} ({result.reconstruction.faces} triangles, "
        f"{'watertight' if result.reconstruction.watertight else 'open'})",
        f"reference:      {result.reference.name} ({result.reference.faces} triangles, "
        f"{'watertight' if result.reference.watertight else 'open'}, longest side "
        f"{result.reference.longest_side:.4g})",
        f"samples: {result.reconstruction_samples} on the reconstruction, {result.reference_samples} on the "
        f"reference ({result.reference_samples_kept} scored), seed {settings.seed}; "
        "nearest neighbours between samples (scipy cKDTree); distances in mesh units",
        f"support plane: {support}"
        + ("" if settings.reference_transform is None else "; reference moved by the given 4x4 transform"),
    ]
    return "\n".join(lines)
