"""The paper's table and figures from the paper study's rows (`make paper`).

`hapticli study studies/paper.toml -o out/paper` records and scores the study (see the study file: the
paper's plans over 10 seeds, 30 and 100 contacts over 3, the 30-contact cells nested in the 100-ray
sessions); this script turns its rows into the paper's table (mean and standard deviation over seeds of
every metric, the nested rows starred) and figures like the paper's Figs. 4 and 5 (contacts, GPIS without
and with normals, overlay; seed 0 of the paper's plans).

    python benchmarks/paper.py out/paper [--doc docs/paper.md]

Writes OUT/results.md and OUT/fig4_stairs.png, OUT/fig5_halfpipe.png; with --doc also the page's block
between its paper-table markers.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from hapticli.evaluation.profile import section_polylines
from hapticli.evaluation.reference import load_reference
from hapticli.evaluation.support import AxisPlane
from hapticli.io.contacts import read_contacts
from hapticli.io.meshes import load_mesh
from hapticli.study.tables import groups, mean_sd_text

sys.path.insert(0, str(Path(__file__).resolve().parent))  # benchmarks/ itself
from doc_tables import replace_block

PAPER_PLANS = {"stairs": 15, "halfpipe": 13}  # the paper's sessions: Figs. 4 and 5
METRICS = [  # (key in the study's rows, label in the table)
    ("profile.chamfer_l1", "profile Chamfer-L1 [mm]"),
    ("profile.hausdorff", "profile Hausdorff [mm]"),
    ("surface.chamfer_l1", "3-D Chamfer-L1 [mm]"),
    ("fscore_absolute.fscore", "F-score @ 2 mm"),
    ("surface.normal_consistency", "normal consistency"),
    ("volume.iou", "volumetric IoU"),
]


def paper_table(rows: list[dict]) -> str:
    """The markdown table: per object, contact count and variant, the mean and standard deviation over
    seeds; rows scored on the nested rays of the larger sessions are starred, with a note below."""
    lines = [
        "| object | contacts | seeds | normals | " + " | ".join(label for _, label in METRICS) + " |",
        "|---|---|---|---|" + "---|" * len(METRICS),
    ]
    ordered = sorted(groups(rows), key=lambda g: (list(PAPER_PLANS).index(g.labels["object"]), g.labels["contacts"]))
    for g in ordered:
        star = "" if g.labels["nested_in"] is None else "*"
        cells = [mean_sd_text(g.mean_sd(key)) for key, _ in METRICS]
        lines.append(
            f"| {g.labels['object']} | {g.labels['contacts']}{star} ({g.detected:.1f} detected) | {len(g.rows)} | "
            f"{g.labels['variant']} | " + " | ".join(cells) + " |"
        )
    nested = sorted({r["nested_in"] for r in rows if r["nested_in"] is not None})
    if nested:
        lines += [
            "",
            f"\\* the contacts made on the rays of the smaller plan within the {nested[-1]}-ray "
            "sessions: spread_rays picks rays one at a time, so an n-ray plan's rays are the first n "
            f"of the {nested[-1]}-ray plan's (recorded there in another travel order).",
        ]
    return "\n".join(lines)


def _sections(mesh, plane: AxisPlane) -> list[np.ndarray]:
    return [np.asarray(p) * 1e3 for p in section_polylines(mesh, plane)]  # (x, z) in mm, as every figure


def figure(cells: dict[str, dict], store: Path, obj: str, path: Path, number: int) -> None:
    """Like the paper's Figs. 4/5: contacts, reconstruction without and with normals, overlay (mm, where the
    paper draws cm: every hapticli figure is in mm)."""
    any_cell = cells["with"]
    reference = load_reference(store / any_cell["session_file"])  # its mesh and the arm's plane, y = 0
    contacts = read_contacts(store / any_cell["contacts_file"])
    p, n = contacts.points[:, [0, 2]] * 1e3, contacts.normals[:, [0, 2]]
    fig, axes = plt.subplots(1, 4, figsize=(16, 4), dpi=130, sharex=True, sharey=True)
    titles = [
        "(a) contacts and measured normals",
        "(b) GPIS without normals",
        "(c) GPIS with normals",
        "(d) overlay: object and GPIS with normals",
    ]
    for i, (ax, title) in enumerate(zip(axes, titles, strict=True)):
        for line in _sections(reference.mesh, reference.arm_plane):
            if i in (0, 3):  # the actual object, as in the paper's photographs
                ax.fill(line[:, 0], line[:, 1], color="0.85", zorder=0)
            ax.plot(line[:, 0], line[:, 1], "-", color="0.4", lw=1, zorder=1, label="object")
        ax.set_title(title, fontsize=9)
        ax.set_aspect("equal")
        ax.grid(True, alpha=0.3)
        ax.set_xlabel("x [mm]")
    for ax, variant in ((axes[1], "without"), (axes[2], "with"), (axes[3], "with")):
        for line in _sections(load_mesh(store / cells[variant]["mesh_file"]), reference.arm_plane):
            ax.plot(line[:, 0], line[:, 1], "-", color="tab:blue", lw=2, zorder=2, label="GPIS")
    for ax in axes[:3]:
        ax.plot(p[:, 0], p[:, 1], "o", color="tab:red", ms=3, zorder=3, label="contacts")
    d = 0.08 * float(np.ptp(p, axis=0).max()) * n  # arrows 8 % of the contacts' extent, in data units
    axes[0].quiver(
        p[:, 0], p[:, 1], d[:, 0], d[:, 1], color="tab:red", angles="xy", scale_units="xy", scale=1, width=0.005
    )
    axes[0].update_datalim(p + d)  # the panels share limits that hold every arrow tip
    axes[0].autoscale_view()
    axes[0].set_ylabel("z [mm]")
    arrow = plt.Line2D([], [], color="tab:red", marker=r"$\rightarrow$", ms=12, ls="none", label="measured normals")
    labelled = {label: h for ax in axes for h, label in zip(*ax.get_legend_handles_labels(), strict=True)}
    labelled["measured normals"] = arrow
    fig.legend(labelled.values(), labelled.keys(), loc="lower center", ncol=len(labelled), fontsize=8, frameon=False)
    fig.suptitle(f"Fig. {number}: '{obj.capitalize()}', {len(p)} contacts (simulated session, arm plane y = 0)")
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("study", type=Path, help="the paper study's output folder (hapticli study ... -o)")
    ap.add_argument("--store", type=Path, help="its artefact store, a directory (default: STUDY/store)")
    ap.add_argument("--doc", type=Path, help="update the paper table of this page (docs/paper.md)")
    args = ap.parse_args()
    rows = [json.loads(line) for line in (args.study / "rows.jsonl").read_text().splitlines()]
    failed = [r["cell"] for r in rows if r["status"] != "ok"]
    if failed:
        raise SystemExit(f"error: {len(failed)} cells of the study failed ({', '.join(failed[:3])}...): no table")
    table = paper_table(rows)
    (args.study / "results.md").write_text(table + "\n")
    store = args.store or args.study / "store"
    for number, (obj, count) in enumerate(PAPER_PLANS.items(), start=4):
        cells = {
            r["variant"]: r
            for r in rows
            if r["object"] == obj and r["contacts"] == count and r["seed"] == 0 and r["nested_in"] is None
        }
        figure(cells, store, obj, args.study / f"fig{number}_{obj}.png", number)
    if args.doc:
        replace_block(args.doc, "paper-table", table)
    print(table)


if __name__ == "__main__":
    main()
