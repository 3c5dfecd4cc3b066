"""How well `record --explore` reconstructs an unknown object, against the mesh-aware spread and a blind grid.

Reconstruction error (Chamfer-L1 of evaluation, in % of the reference's longest side; reconstructions
closed on the table, `--support-plane z=0`, planar profiles extruded by the objects' depth 0.08 m) against
the number of touches, on the lock-step bench, for three ways of choosing rays:

- explore: ExplorePlanner, which knows the region (the object's bounding box grown by 3 cm, from the table
  up: `record --sim`'s default) and the outcomes so far, nothing else;
- spread: spread_rays (`--contacts N`), the oracle that plans on the true mesh;
- grid: grid_plan, a blind lattice of rays into the same region, coarse to fine.

Shapes: stairs and halfpipe on planar4, every mesh in shared/meshes on arm6 (placed as `record --sim MESH`
places it), 3 seeds. Each (method, shape, seed) is ONE session, scored on prefixes of its rays: explore
touches n are the first rays up to its n-th contact (a shorter exploration is a prefix of a longer one);
spread n are the rays of the n-ray spread plan inside the 60-ray session (hapticli.study.nesting); grid n
are its first n rays. Also `--until` sessions (explore with --until UNTIL, at most 60 touches) and, at seed
0, the time the planner's next_ray takes (up to 100 touches). Sessions run in parallel (--workers).

    PYTHONPATH=. python benchmarks/exploration.py [--quick] [--json rows.json] [--png figure.png]
    PYTHONPATH=. python benchmarks/exploration.py --report rows.json [more.json]  # the table from saved rows
    PYTHONPATH=. python benchmarks/exploration.py --keep DIR ...     # the sessions stay in DIR
    PYTHONPATH=. python benchmarks/exploration.py --rescore DIR ...  # detect + score them again, no recording

--rescore measures a change to detection (or reconstruction) on the very same sessions: a kept session's
rays are fixed, only what is made of them changes. --methods, --shapes and --seeds choose among them.

Progress on stderr, the Markdown table and the checks of issue 13 on stdout.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from hapticli.cli.common import progress
from hapticli.config.arm import load_arm
from hapticli.detection.batch import detect_session
from hapticli.errors import HapticliError
from hapticli.evaluation.evaluate import evaluate_meshes
from hapticli.evaluation.reference import load_reference
from hapticli.io.contacts import clean_contacts
from hapticli.reconstruction import reconstruct
from hapticli.record.benches import record_simulated
from hapticli.record.explore import Region
from hapticli.record.grid import grid_plan
from hapticli.record.rays import EventSink, Outcome
from hapticli.record.spread import spread_rays
from hapticli.session.reader import load_session
from hapticli.sim.config import load_sim_config
from hapticli.sim.world import object_in_base
from hapticli.study.nesting import contact_rays, nested_rays
from hapticli.study.options import EVALUATE as EVALUATE_SCHEMA
from hapticli.study.options import checked, checked_variant, evaluation_settings, reconstruct_options, reconstruct_plain

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # tests/support: where shared/ is
sys.path.insert(0, str(Path(__file__).resolve().parent))  # benchmarks/ itself
from exploration_report import report
from support.shared import shared_dir

TOUCHES = (5, 10, 13, 15, 20, 30, 40)  # 13: the paper's halfpipe session
SPREAD_RAYS = 60  # the spread session; its 60 rays are the reference of the --until check
GRID_RAYS = (50, 60, 70, 80)  # grid prefixes beyond TOUCHES: how many it needs to match explore
TIMED_TOUCHES = 100  # seed 0's exploration runs this far: planning time at 100 contacts
UNTIL_CAP = 60
DEPTH = 0.08  # m: the simulated objects' depth across a planar arm's plane (hapticli/sim/objects.py)
EVALUATE = {"samples": 50_000, "tau": "2mm"}  # as the paper's study


@dataclass(frozen=True)
class Job:
    """One session: `method` (explore, spread, grid, until) on `shape` with `arm`, `rays` its length
    (explore and until: touches; spread and grid: rays)."""

    method: str
    shape: str  # stairs, halfpipe or a mesh path
    arm: str
    seed: int
    rays: int
    until: float | None = None  # m

    @property
    def name(self) -> str:
        return f"{self.method} {Path(self.shape).stem} seed {self.seed}"


def shapes(quick: bool, only: Sequence[str] | None = None) -> list[tuple[str, str]]:
    """(object, arm): the planar shapes and every shared mesh (quick: halfpipe and the torus; `only`: those
    whose name, a mesh's file stem, is listed)."""
    meshes = sorted(str(p) for p in (shared_dir() / "meshes").glob("*.stl"))
    if not meshes:
        raise SystemExit(f"error: no meshes in {shared_dir() / 'meshes'}")
    if quick:
        return [("halfpipe", "planar4"), (next(m for m in meshes if "torus" in m), "arm6")]
    every = [("stairs", "planar4"), ("halfpipe", "planar4")] + [(m, "arm6") for m in meshes]
    if only is None:
        return every
    names = {Path(shape).stem for shape, _ in every}
    if unknown := sorted(set(only) - names):
        raise SystemExit(f"error: --shapes: no shape {', '.join(unknown)} (the shapes: {', '.join(sorted(names))})")
    return [(shape, arm) for shape, arm in every if Path(shape).stem in only]


METHODS = ("explore", "spread", "grid", "until")


def jobs(
    quick: bool, seeds: int, until: float, methods: Sequence[str] = METHODS, only: Sequence[str] | None = None
) -> list[Job]:
    """Every session of the benchmark (of `methods`, on the shapes `only` names or all), longest first (the
    pool finishes together)."""
    out = []
    for shape, arm in shapes(quick, only):
        for seed in range(seeds):
            explore = TIMED_TOUCHES if seed == 0 else max(TOUCHES)
            out += [
                Job("explore", shape, arm, seed, explore),
                Job("spread", shape, arm, seed, SPREAD_RAYS),
                Job("grid", shape, arm, seed, max(GRID_RAYS)),
                Job("until", shape, arm, seed, UNTIL_CAP, until),
            ]
    return sorted((j for j in out if j.method in methods), key=lambda j: -j.rays)


class TimedRays:
    """A RaySource that passes a planner's rays through, timing each next_ray and keeping the outcomes."""

    def __init__(self, planner: Any) -> None:
        self.planner = planner
        self.origin = planner.origin
        self.calls: list[tuple[int, float]] = []  # (contacts so far, seconds) per next_ray
        self.outcomes: list[Any] = []

    @property
    def planned(self) -> int:
        return self.planner.planned

    def travel_height(self) -> float:
        return self.planner.travel_height()

    def next_ray(self, outcomes: Sequence[Any], events: EventSink):
        started = time.perf_counter()
        ray = self.planner.next_ray(outcomes, events)
        self.calls.append((contacts_in(outcomes), time.perf_counter() - started))
        self.outcomes = list(outcomes)
        return ray


def contacts_in(outcomes: Sequence[Any]) -> int:
    """How many of the ray outcomes are contacts."""
    return sum(o.kind is Outcome.CONTACT for o in outcomes)


def bench(job: Job):
    """The arm, the sim configuration, the object in the base frame and the region around it."""
    arm = load_arm(job.arm)
    overrides = {"object": {"name": job.shape}}
    sim = load_sim_config(None, seed=job.seed, overrides=overrides, arm_defaults=arm.sim_defaults)
    mesh = object_in_base(sim)
    return arm, sim, mesh, Region.around(mesh.bounds)


def rays_source(job: Job, arm, sim, mesh, region):
    """The job's RaySource (explore and until wrapped in TimedRays)."""
    if job.method == "spread":
        return spread_rays(mesh, arm, job.rays, job.seed, sim.approach_speed)
    if job.method == "grid":
        return grid_plan(region, arm, job.rays, sim.approach_speed)
    from hapticli.record.explore import ExplorePlanner

    planner = ExplorePlanner(region, arm, job.rays, until=job.until, approach_speed=sim.approach_speed, seed=job.seed)
    return TimedRays(planner)


def prefixes(job: Job, source, mesh, arm, sim, count: int) -> dict[int, np.ndarray | int]:
    """Touches -> the session's ray numbers that make them: an array (spread, nested), or a count k
    (the first k rays)."""
    if job.method == "spread":
        counts = (*TOUCHES, SPREAD_RAYS)
        return {n: nested_rays(source, spread_rays(mesh, arm, n, job.seed, sim.approach_speed)) for n in counts}
    if job.method == "grid":
        return {n: n for n in (*TOUCHES, *GRID_RAYS) if n <= count}
    if job.method == "until":
        return {contacts_in(source.outcomes): len(source.outcomes)}
    from hapticli.record.explore.planner import max_rays

    # explore: the rays up to its n-th contact, or as many as a session for n touches may try
    made = np.cumsum([contacts_in([o]) for o in source.outcomes])
    return {
        n: min(int(np.searchsorted(made, n) + 1), max_rays(n)) for n in TOUCHES if n <= (made[-1] if len(made) else 0)
    }


def score(contacts, reference, planar: bool) -> dict[str, Any]:
    """Reconstruct (support z = 0, a planar profile extruded by DEPTH) and evaluate against the reference."""
    variant = checked_variant({"support": "z=0", **({"depth": DEPTH} if planar else {})}, "exploration")
    try:
        cleaned = clean_contacts(contacts, "contacts")
        result = reconstruct(cleaned.points, cleaned.normals, reconstruct_options(reconstruct_plain(variant)))
        settings = evaluation_settings(checked(EVALUATE, EVALUATE_SCHEMA, "evaluate"), reference)
        evaluation = evaluate_meshes(result.mesh, reference.mesh, settings).to_dict()
    except HapticliError as exc:
        return {"error": str(exc)}
    chamfer = evaluation["surface"]["chamfer_l1"]
    return {"chamfer_mm": 1e3 * chamfer, "chamfer_pct": 100 * chamfer / evaluation["reference"]["longest_side"]}


def record(job: Job, folder: Path) -> Path:
    """Record the job's session into `folder` and write beside it what scoring needs (SESSION.json: the job,
    the fields common to its rows, the rays of every prefix); the session's path."""
    arm, sim, mesh, region = bench(job)
    source = rays_source(job, arm, sim, mesh, region)
    path = folder / f"{job.method}_{Path(job.shape).stem}_{job.seed}.mcap"
    started = time.perf_counter()
    summary = record_simulated(path, arm, sim, mesh, source, replace=True)
    if summary.fault is not None:
        raise summary.fault
    ran = summary.contacts + summary.misses + summary.unreachable
    common = {**asdict(job), "shape": Path(job.shape).stem, "record_s": time.perf_counter() - started, "rays_run": ran}
    if isinstance(source, TimedRays):
        common |= {"next_ray_s": source.calls, "end_reason": end_reason(path)}
    made = prefixes(job, source, mesh, arm, sim, ran)
    kept = {"common": common, "contacts": summary.contacts, "prefixes": [[n, as_json(r)] for n, r in made.items()]}
    path.with_suffix(".json").write_text(json.dumps(kept))
    return path


def end_reason(path: Path) -> str:
    """Why an exploration session ended (its last 'explored' event), or ''."""
    ended = [e.fields.get("reason", e.text) for e in load_session(path).events if e.kind == "explored"]
    return ended[-1] if ended else ""


def as_json(rays: np.ndarray | int) -> list[int] | int:
    """A prefix's rays for SESSION.json: the ray numbers (a nested plan) or the count of first rays."""
    return rays.tolist() if isinstance(rays, np.ndarray) else int(rays)


def rescore(path: Path) -> list[dict[str, Any]]:
    """Detect once and score every prefix of a recorded session (`record`'s SESSION.json beside it): one row
    per prefix. The detector runs as the code is now, so a kept session measures a change to detection."""
    kept = json.loads(path.with_suffix(".json").read_text())
    common = kept["common"]
    session = load_session(path, require=("imu", "joints"))
    detection = detect_session(session)
    rays_of = contact_rays(session.events, detection.contacts.t)
    reference = load_reference(path)
    planar = session.arm().plane_normal is not None
    if not kept["prefixes"]:  # an exploration that ended before its first scored prefix is a note, not a silence
        return [{**common, "error": f"ended after {kept['contacts']} touches ({common.get('end_reason')})"}]
    rows = []
    for touches, rays in kept["prefixes"]:
        keep = np.isin(rays_of, rays) if isinstance(rays, list) else (rays_of >= 0) & (rays_of < rays)
        rays_used = len(rays) if isinstance(rays, list) else rays
        scored = score(detection.contacts.subset(keep), reference, planar)
        rows.append({**common, "touches": touches, "rays_used": rays_used, "detected": int(keep.sum()), **scored})
    return rows


def run(job: Job, folder: str, keep: bool = False) -> list[dict[str, Any]]:
    """Record the job's session, detect once, score every prefix: one row per prefix. The session and its
    SESSION.json stay in `folder` with `keep`, for rescore."""
    path = record(job, Path(folder))
    try:
        return rescore(path)
    finally:
        if not keep:
            path.unlink()
            path.with_suffix(".json").unlink()


def kept_sessions(folders: Sequence[Path], methods: Sequence[str], only: Sequence[str] | None, seeds: int):
    """The sessions `--keep` left in `folders` (those of `methods`, of the shapes `only` names, of seeds
    below `seeds`), longest first."""
    found = []
    for path in sorted(p.with_suffix(".mcap") for folder in folders for p in folder.glob("*.json")):
        common = json.loads(path.with_suffix(".json").read_text())["common"]  # a session without one failed
        if common["method"] in methods and (only is None or common["shape"] in only) and common["seed"] < seeds:
            found.append((common["rays"], path))
    if not found:
        raise SystemExit(f"error: --rescore: no kept sessions in {', '.join(map(str, folders))}")
    return [path for _, path in sorted(found, key=lambda f: -f[0])]


def in_pool(
    work: Callable[[Any], list[dict[str, Any]]], items: Sequence[Any], workers: int, name: Callable[[Any], str]
):
    """work(item) for every item in a process pool, their rows together; progress on stderr as they finish."""
    rows: list[dict[str, Any]] = []
    started = time.perf_counter()
    with ProcessPoolExecutor(workers) as pool:
        futures = {pool.submit(work, item): item for item in items}
        for done, future in enumerate(as_completed(futures), start=1):
            item = futures[future]
            try:
                made = future.result()
            except Exception as exc:  # one failed session is a note, not the end of the benchmark
                made = [{**failed(item), "error": f"{type(exc).__name__}: {exc}"}]
            rows += made
            minutes = (time.perf_counter() - started) / 60
            progress(f"[{done}/{len(items)}, {minutes:.1f} min] {name(item)}: {len(made)} prefixes scored")
    return rows


def failed(item: Job | Path) -> dict[str, Any]:
    """The row fields that name a session whose work failed."""
    if isinstance(item, Job):
        return {**asdict(item), "shape": Path(item.shape).stem}
    return json.loads(item.with_suffix(".json").read_text())["common"]


def run_all(todo: list[Job], workers: int, keep: Path | None) -> list[dict[str, Any]]:
    """Every job in a process pool (their sessions kept in `keep` if given)."""
    if keep is not None:
        keep.mkdir(parents=True, exist_ok=True)
        return in_pool(partial(run, folder=str(keep), keep=True), todo, workers, lambda j: j.name)
    with tempfile.TemporaryDirectory(prefix="exploration-") as folder:
        return in_pool(partial(run, folder=folder), todo, workers, lambda j: j.name)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="1 seed, halfpipe and the torus only")
    ap.add_argument("--seeds", type=int, default=3, help="seeds per shape (default 3; --quick: 1)")
    ap.add_argument("--until", type=float, default=0.002, help="the --until sessions' std [m] (default 0.002)")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="parallel sessions (default: cores)")
    ap.add_argument("--methods", nargs="+", choices=METHODS, default=list(METHODS), help="(default: all)")
    ap.add_argument("--shapes", nargs="+", metavar="NAME", help="only these shapes (a mesh: its file stem)")
    ap.add_argument("--json", type=Path, help="write the raw rows (one per scored prefix) to this file")
    ap.add_argument("--png", type=Path, help="draw the error curves into this PNG")
    ap.add_argument("--report", type=Path, nargs="+", metavar="ROWS", help="no sessions: report earlier --json rows")
    ap.add_argument("--keep", type=Path, metavar="DIR", help="keep the sessions in DIR (each with its SESSION.json)")
    ap.add_argument(
        "--rescore", type=Path, nargs="+", metavar="DIR", help="no recording: detect and score the sessions kept in DIR"
    )
    args = ap.parse_args()
    if args.report is not None:
        rows = [row for path in args.report for row in json.loads(path.read_text())]
    else:
        seeds = 1 if args.quick else args.seeds
        if args.rescore is not None:
            kept = kept_sessions(args.rescore, args.methods, args.shapes, seeds)
            progress(f"exploration: rescoring {len(kept)} kept sessions on {args.workers} workers")
            rows = in_pool(rescore, kept, args.workers, lambda p: p.stem)
        else:
            todo = jobs(args.quick, seeds, args.until, args.methods, args.shapes)
            progress(f"exploration: {len(todo)} sessions on {args.workers} workers")
            rows = run_all(todo, args.workers, args.keep)
        if args.json is not None:
            args.json.write_text(json.dumps(rows, indent=1))
    print(report(rows, args.png))


if __name__ == "__main__":
    main()
