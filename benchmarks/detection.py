"""Contact detection scored against the simulator's ground truth, per object and seed.

    python benchmarks/detection.py SESSION.mcap ...          score recorded sessions
    python benchmarks/detection.py --record OUT_DIR           record the default plans first (stairs and
        [--seeds 0,1,2] [--arm6-contacts 100]                 halfpipe on planar4, a 6-DOF session on
                                                              arm6), through `hapticli record --sim`

Prints one row per session: contacts true/detected, precision, recall, make-time error (median/max),
normal error (median/90th percentile) against twice the simulated orientation noise, position error
(median/90th percentile, and the median signed error along the true normal).
"""

from __future__ import annotations

import argparse
import math
import subprocess
import sys
import time
import tomllib
from pathlib import Path

from hapticli.detection.batch import detect_session
from hapticli.detection.scoring import score
from hapticli.errors import HapticliError
from hapticli.session.reader import load_session

OBJECTS = (("stairs", "planar4", None), ("halfpipe", "planar4", None))
ARM6_OBJECT = "stairs"


def record(out_dir: Path, seeds: list[int], arm6_contacts: int) -> list[Path]:
    """Sessions of the default plans (and one 6-DOF session per seed) via the record command."""
    out_dir.mkdir(parents=True, exist_ok=True)
    jobs = [(obj, arm, n, seed) for seed in seeds for obj, arm, n in OBJECTS]
    if arm6_contacts > 0:
        jobs += [(ARM6_OBJECT, "arm6", arm6_contacts, seed) for seed in seeds]
    paths = []
    for obj, arm, n, seed in jobs:
        path = out_dir / f"{obj}_{arm}_seed{seed}.mcap"
        cmd = [sys.executable, "-m", "hapticli", "-q", "record", "--sim", obj, "--seed", str(seed), "-o", str(path)]
        if arm != "planar4":
            cmd += ["--arm", arm]
        if n is not None:
            cmd += ["--contacts", str(n)]
        t0 = time.monotonic()
        subprocess.run(cmd, check=True)
        print(f"recorded {path.name} in {time.monotonic() - t0:.1f} s wall", file=sys.stderr)
        paths.append(path)
    return paths


def _orientation_noise_deg(metadata: dict[str, dict[str, str]]) -> float:
    text = metadata.get("sim", {}).get("toml")
    if not text:
        return math.nan
    return float(tomllib.loads(text).get("sensor", {}).get("orientation_noise_deg", math.nan))


HEADER = (
    f"{'session':28s} {'object':9s} {'arm':8s} {'seed':>4s} {'true':>4s} {'det':>4s} {'prec':>5s} {'recall':>6s} "
    f"{'make ms':>13s} {'normal deg':>11s} {'2x noise':>8s} {'pos mm':>11s} {'along n':>7s} {'align':>22s}"
)


def row(path: Path) -> str:
    session = load_session(path, require=("imu", "joints", "ground_truth"))
    det = detect_session(session)
    gt = session.ground_truth
    sc = score(det.contacts, gt.t_make, gt.point, gt.normal)
    s = sc.summary()
    meta = session.metadata
    yaw = math.degrees(det.alignment.rotation.as_euler("ZYX")[0])
    return (
        f"{path.name[:28]:28s} {meta.get('sim', {}).get('object', '?')[:9]:9s} "
        f"{meta.get('arm', {}).get('name', '?')[:8]:8s} "
        f"{meta.get('sim', {}).get('seed', '?'):>4s} {sc.truth:4d} {sc.detected:4d} {s['precision']:5.3f} "
        f"{s['recall']:6.3f} {s['make_err_median_ms']:6.1f}/{s['make_err_max_ms']:6.1f} "
        f"{s['normal_err_median_deg']:5.2f}/{s['normal_err_p90_deg']:5.2f} {2 * _orientation_noise_deg(meta):8.2f} "
        f"{s['pos_err_median_mm']:5.2f}/{s['pos_err_p90_mm']:5.2f} {s['pos_err_normal_median_mm']:7.2f} "
        f"yaw {yaw:7.2f} +-{math.degrees(det.alignment.spread):4.2f}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("sessions", nargs="*", type=Path)
    ap.add_argument("--record", type=Path, metavar="OUT_DIR", help="record the default sessions into OUT_DIR first")
    ap.add_argument("--seeds", default="0,1,2", help="seeds to record (comma-separated)")
    ap.add_argument("--arm6-contacts", type=int, default=100, help="contacts of the 6-DOF session (0: none)")
    args = ap.parse_args()
    paths = list(args.sessions)
    if args.record is not None:
        paths += record(args.record, [int(s) for s in args.seeds.split(",")], args.arm6_contacts)
    if not paths:
        ap.error("give session files or --record OUT_DIR")
    print(HEADER)
    for path in paths:
        try:
            print(row(path))
        except HapticliError as exc:
            print(f"{path.name[:28]:28s} error: {exc}")
    print(
        "make ms: median/max |detected - true make|; normal deg and pos mm: median/90th percentile; "
        "along n: median signed position error along the true normal (+ outside)"
    )


if __name__ == "__main__":
    main()
