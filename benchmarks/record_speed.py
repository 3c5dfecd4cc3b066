"""Wall time of simulated recording sessions on both benches: the paper's default plans on
planar4 and a 100-ray plan on arm6, each through `hapticli record --sim` in its own process.

    python benchmarks/record_speed.py [--seed 0] [--out out/record_speed] [--arm6-object stairs]
        [--no-realtime]

One row per session: bench, object, arm, contacts made / misses / unreachable of the planned rays,
simulated session seconds, wall seconds of the whole command (start-up included) and their ratio. The
real-time bench's wall time depends on what else the machine is doing (run this alone); the lock-step
bench's data do not, only its wall time does.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import time
from pathlib import Path

SUMMARY = re.compile(
    r"contacts (\d+)/(\d+), misses (\d+), unreachable (\d+), elapsed [\d.]+ s "
    r"\(session ([\d.]+) s\)"
)


def record(out: Path, bench: str, obj: str, arm: str, contacts: int | None, seed: int) -> str:
    """One session; its table row."""
    path = out / f"{obj}_{arm}_{bench}_s{seed}.mcap"
    cmd = [
        sys.executable,
        "-m",
        "hapticli",
        "record",
        "--sim",
        obj,
        "--arm",
        arm,
        f"--{bench}",
        "--seed",
        str(seed),
        "--force",
        "-o",
        str(path),
    ]
    cmd += [] if contacts is None else ["--contacts", str(contacts)]
    t0 = time.monotonic()
    done = subprocess.run(cmd, check=True, capture_output=True, text=True)
    wall = time.monotonic() - t0
    match = SUMMARY.search(done.stdout)
    if match is None:
        raise SystemExit(f"{path}: no summary line in the record command's output: {done.stdout!r}")
    made, planned, misses, unreachable, session = match.groups()
    name = Path(obj).stem
    return (
        f"| {bench} | {name} | {arm} | {made}/{planned} | {misses} | {unreachable} | {float(session):.1f} | "
        f"{wall:.1f} | {float(session) / wall:.1f} |"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("out/record_speed"))
    ap.add_argument("--arm6-object", default="stairs", help="object of the 6-DOF session (name or STL)")
    ap.add_argument("--no-realtime", action="store_true", help="skip the real-time bench")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    jobs = [
        ("lockstep", "stairs", "planar4", None),
        ("lockstep", "halfpipe", "planar4", None),
        ("lockstep", args.arm6_object, "arm6", 100),
    ]
    if not args.no_realtime:
        jobs += [("realtime", "stairs", "planar4", None), ("realtime", "halfpipe", "planar4", None)]
    print("| bench | object | arm | contacts | misses | unreachable | session s | wall s | session/wall |")
    print("|---|---|---|---|---|---|---|---|---|")
    for bench, obj, arm, contacts in jobs:
        print(record(args.out, bench, obj, arm, contacts, args.seed), flush=True)


if __name__ == "__main__":
    main()
