"""The paper's experiments with numbers: 'Stairs' and 'Halfpipe', GPIS with and without normals.

For each object and seed a simulated session is recorded with the real recorder on the lock-step bench
(`hapticli record --sim OBJ --lockstep`: the same recorder, CANopen and frame decoding as on the emulated
bench, as fast as the CPU allows and the same session for the same seed) with the paper's default plans
(15 contacts on the stairs, 13 on the halfpipe) and with 100-ray plans over fewer seeds, whose first 30
rays in spread order are exactly the 30-ray plan's (nested_rays), so the 30-contact rows come from them;
contacts are detected, the object is reconstructed with and without normals on the planar arm's path
(2-D profile in its plane, extruded by the object's true depth, which a planar arm cannot observe), and
scored against the session's reference mesh: the 2-D profile in the arm's plane (the metric that matters
for a planar arm) and the 3-D surface (table excluded). Sessions are cached in OUT/sessions, so a re-run
only recomputes what is missing.

    python benchmarks/paper.py --out out/paper [--seeds 10] [--more-seeds 3] [--jobs 2] [--doc docs/paper.md]

Writes OUT/results.md (the table; with --doc also the page's block between its paper markers),
OUT/results.json, OUT/fig4_stairs.png and OUT/fig5_halfpipe.png (like the paper's Figs. 4 and 5).
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import trimesh

from hapticli.config.arm import ArmConfig, load_arm
from hapticli.detection.batch import detect_contacts
from hapticli.evaluation.evaluate import evaluate_meshes
from hapticli.evaluation.profile import section_polylines
from hapticli.evaluation.reference import Reference, session_reference
from hapticli.evaluation.result import EvaluationSettings
from hapticli.io.contacts import Contacts, clean_contacts
from hapticli.reconstruction import ReconstructOptions, reconstruct
from hapticli.record.benches import record_simulated
from hapticli.record.plan import Plan
from hapticli.record.spread import DEFAULT_CONTACTS, spread_rays
from hapticli.session.events import Event
from hapticli.session.reader import load_session
from hapticli.sim.config import SimConfig, load_sim_config
from hapticli.sim.world import object_in_base

sys.path.insert(0, str(Path(__file__).resolve().parent))  # benchmarks/ itself, when imported by the tests
from doc_tables import replace_block

OBJECTS = {obj: DEFAULT_CONTACTS[obj] for obj in ("stairs", "halfpipe")}  # the paper's contact counts
MORE_CONTACTS = (30, 100)
METRICS = [  # (key, label, scale, unit)
    ("profile_chamfer", "profile Chamfer-L1", 1e3, "mm"),
    ("profile_hausdorff", "profile Hausdorff", 1e3, "mm"),
    ("chamfer", "3-D Chamfer-L1", 1e3, "mm"),
    ("fscore", "F-score @ 2 mm", 1.0, ""),
    ("normal_consistency", "normal consistency", 1.0, ""),
    ("iou", "volumetric IoU", 1.0, ""),
]


def bench_inputs(obj: str, seed: int) -> tuple[ArmConfig, SimConfig, trimesh.Trimesh]:
    """The arm, sim file and object mesh of `hapticli record --sim OBJ --lockstep --seed S`."""
    arm = load_arm("planar4")
    sim = load_sim_config(
        None, seed=seed, overrides={"object": {"name": obj}, "lockstep": True}, arm_defaults=arm.sim_defaults
    )
    return arm, sim, object_in_base(sim)


def record(path: Path, arm: ArmConfig, sim: SimConfig, mesh: trimesh.Trimesh, plan: Plan) -> None:
    """One simulated session through the real recorder, as `hapticli record --sim OBJ --lockstep --seed S
    --contacts N` writes it, but in this process (no interpreter start per session). Written to a
    temporary name and renamed, so an interrupted study never leaves a half session for a re-run to reuse."""
    if path.exists():
        return
    partial = path.with_suffix(".partial")
    summary = record_simulated(partial, arm, sim, mesh, plan)
    if summary.fault is not None:
        raise summary.fault
    partial.replace(path)


def nested_rays(session_plan: Plan, smaller: Plan) -> np.ndarray:
    """Numbers (in the session's plan, which is in travel order) of the rays of a smaller spread plan.
    spread_rays picks rays one at a time and only then orders them for travel, so the rays of an n-ray
    plan are the first n it picks for any larger count: a smaller study nested in the larger sessions."""
    starts = np.array([r.start for r in session_plan.rays])
    index = [int(np.flatnonzero((starts == r.start).all(axis=1))[0]) for r in smaller.rays]
    return np.array(sorted(index))


def contact_rays(events: list[Event], t: np.ndarray) -> np.ndarray:
    """The ray each contact time belongs to: the one whose 'approach' event came last before it (-1 before
    the first)."""
    approaches = [(e.t, int(e.fields["ray"])) for e in events if e.kind == "approach"]
    times = np.array([a[0] for a in approaches])
    rays = np.array([a[1] for a in approaches] + [-1])
    return rays[np.searchsorted(times, t, side="right") - 1]


def evaluate(contacts: Contacts, ref: Reference) -> dict:
    """Reconstruct with and without normals, evaluate against the session's reference (its table and the
    arm's plane as `hapticli evaluate` takes them); metrics per method."""
    reference = ref.mesh
    depth = float(np.ptp(reference.vertices[:, 1]))
    settings = EvaluationSettings(samples=50_000, seed=0, tau=2e-3, support=ref.support(), plane=ref.arm_plane)
    out: dict = {"contacts": len(contacts)}
    for normals in (True, False):
        rec = reconstruct(
            contacts.points, contacts.normals, ReconstructOptions(normals=normals, depth=depth, planar=True)
        )
        result = evaluate_meshes(rec.mesh, reference, settings)
        out["with" if normals else "without"] = {
            "profile_chamfer": result.profile.chamfer_l1,
            "profile_hausdorff": result.profile.hausdorff,
            "chamfer": result.surface.chamfer_l1,
            "fscore": result.fscore_absolute.fscore,
            "normal_consistency": result.surface.normal_consistency,
            "iou": result.volume.iou,
            "contour": [rec.plane.to_space(c)[:, [0, 2]].tolist() for c in rec.contours],
        }
    out["points"] = contacts.points[:, [0, 2]].tolist()
    out["normals"] = contacts.normals[:, [0, 2]].tolist()
    out["section"] = [p.tolist() for p in section_polylines(reference, ref.arm_plane)]
    return out


Job = tuple[str, int, int, tuple[int, ...]]  # object, rays planned, seed, contact counts scored


def study(seeds: int, more_seeds: int, more: tuple[int, ...]) -> list[Job]:
    """Every session: the paper's plans over `seeds` seeds; the largest further count over `more_seeds`
    (a 100-contact session is seven times as long as the paper's), scored at every further count, the
    smaller ones on their nested rays (nested_rays)."""
    jobs = [(obj, n, s, (n,)) for obj, n in OBJECTS.items() for s in range(seeds)]
    if more:
        jobs += [(obj, max(more), s, tuple(sorted(more))) for obj in OBJECTS for s in range(more_seeds)]
    return jobs


def summarise(results: dict, more: tuple[int, ...]) -> str:
    """The markdown table: mean and standard deviation over seeds of every metric; rows scored on the
    nested rays of the larger sessions are starred, with a note below the table."""
    lines = [
        "| object | contacts | seeds | normals | "
        + " | ".join(f"{label}" + (f" [{u}]" if u else "") for _, label, _, u in METRICS)
        + " |",
        "|---|---|---|---|" + "---|" * len(METRICS),
    ]
    counts = sorted(
        {(obj, n) for obj, n, _ in (k.rsplit("_", 2) for k in results)},
        key=lambda c: (list(OBJECTS).index(c[0]), int(c[1])),
    )
    for obj, n in counts:
        runs = [r for k, r in results.items() if k.rsplit("_", 1)[0] == f"{obj}_{n}"]
        detected = np.mean([r["contacts"] for r in runs])
        for method in ("without", "with"):
            cells = []
            for key, _, scale, _ in METRICS:
                v = np.array([r[method][key] for r in runs if r[method][key] is not None], float) * scale
                cells.append(f"{v.mean():.3g} +- {v.std():.2g}" if len(v) else "n/a")
            star = "*" if more and int(n) in more and int(n) < max(more) else ""
            lines.append(
                f"| {obj} | {n}{star} ({detected:.1f} detected) | {len(runs)} | {method} | " + " | ".join(cells) + " |"
            )
    if any(n < max(more) for n in more):
        lines += [
            "",
            f"\\* the contacts made on the rays of the smaller plan within the {max(more)}-ray "
            "sessions: spread_rays picks rays one at a time, so an n-ray plan's rays are the first n "
            f"of the {max(more)}-ray plan's (recorded there in another travel order).",
        ]
    return "\n".join(lines)


def figure(run: dict, obj: str, path: Path, number: int) -> None:
    """Like the paper's Figs. 4/5: contacts, reconstruction without and with normals, overlay (cm)."""
    fig, axes = plt.subplots(1, 4, figsize=(16, 4), dpi=130, sharex=True, sharey=True)
    titles = [
        "(a) contacts and measured normals",
        "(b) GPIS without normals",
        "(c) GPIS with normals",
        "(d) overlay: object and GPIS with normals",
    ]
    p, n = np.array(run["points"]) * 100, np.array(run["normals"])
    for i, (ax, title) in enumerate(zip(axes, titles, strict=True)):
        for line in run["section"]:
            line = np.array(line) * 100
            if i in (0, 3):  # the actual object, as in the paper's photographs
                ax.fill(line[:, 0], line[:, 1], color="0.85", zorder=0)
            ax.plot(line[:, 0], line[:, 1], "-", color="0.4", lw=1, zorder=1)
        ax.set_title(title, fontsize=9)
        ax.set_aspect("equal")
        ax.grid(True, alpha=0.3)
        ax.set_xlabel("x [cm]")
    for ax, method in ((axes[1], "without"), (axes[2], "with"), (axes[3], "with")):
        for c in run[method]["contour"]:
            c = np.vstack([c, c[:1]]) * 100
            ax.plot(c[:, 0], c[:, 1], "-", color="tab:blue", lw=2, zorder=2)
    for ax in axes[:3]:
        ax.plot(p[:, 0], p[:, 1], "o", color="tab:red", ms=3, zorder=3)
    axes[0].quiver(p[:, 0], p[:, 1], n[:, 0], n[:, 1], color="tab:red", angles="xy", width=0.005, zorder=3)
    axes[0].set_ylabel("z [cm]")
    fig.suptitle(f"Fig. {number}: '{obj.capitalize()}', {len(p)} contacts (simulated session, arm plane y = 0)")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def run(job: Job, sessions: Path, started: float) -> list[tuple[str, dict]]:
    """Record (unless cached) one session, detect its contacts, score them at each of the job's counts;
    a line on stderr per count."""
    obj, n, s, counts = job
    path = sessions / f"{obj}_{n}_s{s}.mcap"
    arm, sim, mesh = bench_inputs(obj, s)
    plan = spread_rays(mesh, arm, n, s, sim.approach_speed)
    record(path, arm, sim, mesh, plan)
    session = load_session(path, require=("imu", "joints"))
    reference = session_reference(session)
    contacts = clean_contacts(detect_contacts(session), str(path))
    out = []
    for count in counts:
        subset = contacts
        if count < n:
            rays = nested_rays(plan, spread_rays(mesh, arm, count, s, sim.approach_speed))
            subset = contacts.subset(np.isin(contact_rays(session.events, contacts.t), rays))
        result = evaluate(subset, reference)
        print(
            f"  {path.name} ({count} rays): {result['contacts']} contacts, profile Chamfer-L1 "
            f"{result['without']['profile_chamfer'] * 1e3:.2f} mm without / "
            f"{result['with']['profile_chamfer'] * 1e3:.2f} mm with normals "
            f"({time.perf_counter() - started:.0f} s)",
            file=sys.stderr,
            flush=True,
        )
        out.append((f"{obj}_{count}_{s}", result))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("out/paper"))
    ap.add_argument("--seeds", type=int, default=10, help="seeds of the paper's plans")
    ap.add_argument(
        "--more-seeds",
        type=int,
        default=3,
        help="seeds of the larger counts (sessions of the largest; the others nested in them)",
    )
    ap.add_argument(
        "--jobs", type=int, default=os.cpu_count() or 1, help="sessions recorded and scored at once (one process each)"
    )
    ap.add_argument("--doc", type=Path, help="update the paper table of this page (docs/paper.md)")
    ap.add_argument(
        "--more-contacts",
        default=",".join(map(str, MORE_CONTACTS)),
        help="further contact counts besides the paper's (comma-separated; '' for none)",
    )
    args = ap.parse_args()
    sessions = args.out / "sessions"
    sessions.mkdir(parents=True, exist_ok=True)
    more = tuple(int(v) for v in args.more_contacts.split(",") if v.strip())
    jobs = study(args.seeds, args.more_seeds, more)
    jobs.sort(key=lambda j: -j[1])  # the longest sessions first: the pool's last minutes are not one long job
    started = time.perf_counter()
    print(f"paper study: {len(jobs)} sessions, {args.jobs} at a time", file=sys.stderr)
    with ProcessPoolExecutor(args.jobs) as pool:
        results = dict(
            itertools.chain.from_iterable(pool.map(run, jobs, [sessions] * len(jobs), [started] * len(jobs)))
        )
    table = summarise(results, more)
    (args.out / "results.md").write_text(table + "\n")
    (args.out / "results.json").write_text(
        json.dumps({k: {m: v[m] for m in ("contacts", "with", "without")} for k, v in results.items()}, indent=1)
    )
    for number, (obj, default) in enumerate(OBJECTS.items(), start=4):
        figure(results[f"{obj}_{default}_0"], obj, args.out / f"fig{number}_{obj}.png", number)
    if args.doc:
        replace_block(args.doc, "paper-table", table)
    print(table)
    print(f"paper study: {time.perf_counter() - started:.0f} s; outputs in {args.out}/", file=sys.stderr)


if __name__ == "__main__":
    main()
