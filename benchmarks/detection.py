"""Contact detection scored against the simulator's ground truth, per object and seed.

    python benchmarks/detection.py SESSION.mcap ...       score recorded simulated sessions
    python benchmarks/detection.py --record OUT_DIR       record the default plans first through
        [--seeds 0,1,2] [--arm6-contacts 100]             `hapticli record --sim --lockstep` (stairs and
        [--realtime]                                      halfpipe on planar4, and a 6-DOF session on
                                                          arm6; --realtime: the threaded real-time bench)
    python benchmarks/detection.py --bench [--seeds ...]  the tests' bench sessions (tests/support/
        [--arm6-contacts N]                               recorded.py: rays at known surface points, the
                                                          recorder on the lock-step bench)

One row per session: true and detected contacts (touches shorter than two frames, which no 100 Hz sensor
can resolve, are listed as 'brief' and not counted: tests/support/scoring.py), precision, recall,
make-time error (median/max), normal
error (median/90th percentile over all matched contacts, and the median over confident ones, >= 0.5:
a pad resting on its rim reports the rim's normal by design) against twice the simulated orientation
noise, position error (median/90th percentile, median along the true normal), and the estimated yaw of
the sensor's earth frame.
"""

from __future__ import annotations

import argparse
import math
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

import numpy as np

from hapticli.detection.batch import Detection, detect, detect_session
from hapticli.errors import HapticliError
from hapticli.session.reader import load_session

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # the fixtures in tests/support
from support import recorded
from support.scoring import resolvable, score

PLANAR_OBJECTS = ("stairs", "halfpipe")
ARM6_OBJECT = "stairs"

HEADER = (
    f"{'session':24s} {'object':8s} {'arm':7s} {'seed':>4s} {'true':>4s} {'brief':>5s} {'det':>4s} {'prec':>5s} "
    f"{'recall':>6s} "
    f"{'make ms':>11s} {'normal deg':>11s} {'conf':>9s} {'2x noise':>8s} {'pos mm':>11s} {'conf':>5s} "
    f"{'along n':>7s} {'yaw deg':>7s}"
)
FOOTER = (
    "make ms: median/max |detected - true make|; normal deg, pos mm: median/90th percentile over matched contacts; "
    "conf: number of matched contacts with confidence >= 0.5 and their median normal (deg) / position (mm) error; "
    "along n: median signed position error along the true normal (+ outside)"
)


def format_row(name: str, obj: str, arm: str, seed: str, det: Detection, truth, noise_deg: float) -> str:
    t_make, t_break, point, normal = truth
    keep = resolvable(t_make, t_break)
    s = score(det.contacts, t_make[keep], point[keep], normal[keep]).summary()
    yaw = math.degrees(det.alignment.rotation.as_euler("ZYX")[0])
    return (
        f"{name[:24]:24s} {obj[:8]:8s} {arm[:7]:7s} {seed:>4s} {int(keep.sum()):4d} {int((~keep).sum()):5d} "
        f"{len(det.contacts):4d} "
        f"{s['precision']:5.3f} {s['recall']:6.3f} {s['make_err_median_ms']:5.1f}/{s['make_err_max_ms']:5.1f} "
        f"{s['normal_err_median_deg']:5.2f}/{s['normal_err_p90_deg']:5.1f} {int(s['confident']):3d} "
        f"{s['normal_err_confident_median_deg']:5.2f} {2 * noise_deg:8.2f} "
        f"{s['pos_err_median_mm']:5.2f}/{s['pos_err_p90_mm']:5.2f} {s['pos_err_confident_median_mm']:5.2f} "
        f"{s['pos_err_normal_median_mm']:7.2f} {yaw:7.2f}"
    )


def _orientation_noise_deg(sim_toml: str | None) -> float:
    if not sim_toml:
        return math.nan
    return float(tomllib.loads(sim_toml).get("sensor", {}).get("orientation_noise_deg", math.nan))


def session_row(path: Path) -> str:
    session = load_session(path, require=("imu", "joints", "ground_truth"))
    gt = session.ground_truth
    sim = session.metadata.get("sim", {})
    det = detect_session(session)
    if det.timebase is not None:
        print(f"  {path.name}: {det.timebase.describe()}", file=sys.stderr)
    print(f"  {path.name}: {int(gt.on_rim.sum())} of {len(gt.on_rim)} true contacts on the pad's rim", file=sys.stderr)
    return format_row(
        path.name,
        sim.get("object", "?"),
        session.metadata.get("arm", {}).get("name", "?"),
        sim.get("seed", "?"),
        det,
        (gt.t_make, gt.t_break, gt.point, gt.normal),
        _orientation_noise_deg(sim.get("toml")),
    )


def record(out_dir: Path, seeds: list[int], arm6_contacts: int, realtime: bool) -> list[Path]:
    """Sessions of the default plans (and one 6-DOF session per seed) via the record command."""
    out_dir.mkdir(parents=True, exist_ok=True)
    jobs = [(obj, "planar4", None, seed) for seed in seeds for obj in PLANAR_OBJECTS]
    if arm6_contacts > 0:
        jobs += [(ARM6_OBJECT, "arm6", arm6_contacts, seed) for seed in seeds]
    paths = []
    for obj, arm, n, seed in jobs:
        path = out_dir / f"{obj}_{arm}_seed{seed}{'_realtime' if realtime else ''}.mcap"
        cmd = [sys.executable, "-m", "hapticli", "-q", "record", "--sim", obj, "--seed", str(seed), "--force"]
        cmd += ["-o", str(path)]
        cmd += ["--realtime"] if realtime else ["--lockstep"]
        cmd += [] if arm == "planar4" else ["--arm", arm]
        cmd += [] if n is None else ["--contacts", str(n)]
        t0 = time.monotonic()
        subprocess.run(cmd, check=True)
        print(f"recorded {path.name} in {time.monotonic() - t0:.1f} s wall", file=sys.stderr)
        paths.append(path)
    return paths


def bench_rows(seeds: list[int], arm6_contacts: int) -> None:
    """The test suite's bench sessions (rays at known surface points, recorded on the lock-step bench)."""
    from hapticli.sim.config import load_sim_config

    noise = math.degrees(load_sim_config().sensor.orientation_noise)
    planar = {"stairs": recorded.STAIRS_RAYS, "halfpipe": recorded.HALFPIPE_RAYS}
    jobs = [(obj, "planar4", planar[obj]) for obj in PLANAR_OBJECTS]
    for seed in seeds:
        for obj, arm, rays in jobs + ([(ARM6_OBJECT, "arm6", None)] if arm6_contacts > 0 else []):
            rays = rays if rays is not None else recorded.surface_rays(obj, arm6_contacts, seed)
            t0 = time.monotonic()
            with tempfile.TemporaryDirectory(prefix="hapticli-bench-") as tmp:
                rec = recorded.record_bench(Path(tmp) / "bench.mcap", seed, rays=rays, object_name=obj, arm_name=arm)
            wall = time.monotonic() - t0
            det = detect(arm=rec.arm, **rec.arrays())
            truth = tuple(
                np.array([getattr(c, k) for c in rec.truth]) for k in ("t_make", "t_break", "point", "normal")
            )
            name = f"bench, {len(rays) - rec.summary.unreachable} of {len(rays)} rays"
            print(format_row(name, obj, arm, str(seed), det, truth, noise), flush=True)
            rim = sum(c.on_rim for c in rec.truth)
            print(
                f"  {rec.imu[-1].t:.0f} s session, {rim} contact(s) on the pad's rim, bench {wall:.0f} s wall",
                file=sys.stderr,
            )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("sessions", nargs="*", type=Path)
    ap.add_argument("--record", type=Path, metavar="OUT_DIR", help="record the default sessions into OUT_DIR first")
    ap.add_argument("--bench", action="store_true", help="score the tests' bench sessions as well")
    ap.add_argument("--seeds", default="0,1,2", help="seeds (comma-separated)")
    ap.add_argument("--arm6-contacts", type=int, default=100, help="rays of the 6-DOF session (0: none)")
    ap.add_argument("--realtime", action="store_true", help="--record on the real-time (threaded) bench")
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    paths = list(args.sessions)
    if args.record is not None:
        paths += record(args.record, seeds, args.arm6_contacts, args.realtime)
    if not paths and not args.bench:
        ap.error("give session files, --record OUT_DIR or --bench")
    print(HEADER)
    if args.bench:
        bench_rows(seeds, args.arm6_contacts)
    for path in paths:
        try:
            print(session_row(path))
        except HapticliError as exc:
            print(f"{path.name[:24]:24s} error: {exc}")
    print(FOOTER)


if __name__ == "__main__":
    main()
