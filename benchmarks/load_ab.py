"""load_session's time on one session, this tree against another revision, interleaved in one run.

The reader now checks every CRC the file stores and goes through the Recording interface that also reads
ROS bags (issue 15, issue 18 #1); hapticli's own sessions keep the fixed-layout CDR readers. This measures
what that costs on a large session: each repetition loads the same file with both trees, each in its own
process with its code first on the import path, `--loads` times after one warm-up load (imports and
numba's compilation excluded), and keeps the median of the loads' CPU time (the process's, so that other
users of the machine weigh less than in wall time). Absolute times drift on this shared VM; the ratio of
the medians measured in the same run is the number.

    python benchmarks/load_ab.py SESSION.mcap --against REV [--reps 5] [--loads 5]

SESSION: e.g. `hapticli record --sim stairs --contacts 100 -o s100.mcap` (made with either tree: both read
the other's files).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

from record_ab import REPO, checkout

TIMER = """
import json, statistics, sys, time
from hapticli.session.reader import load_session
path, loads = sys.argv[1], int(sys.argv[2])
s = load_session(path)
times = []
for _ in range(loads):
    t0 = time.process_time()
    s = load_session(path)
    times.append(time.process_time() - t0)
print(json.dumps({"median": statistics.median(times), "imu": len(s.imu.t), "joints": len(s.joints.t)}))
"""


def timed(tree: Path, session: Path, loads: int) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    done = subprocess.run(
        [sys.executable, "-c", TIMER, str(session), str(loads)], cwd=tree, env=env, capture_output=True, text=True
    )
    if done.returncode != 0:
        raise SystemExit(f"error: loading with {tree} failed: {done.stderr.strip().splitlines()[-1]}")
    return json.loads(done.stdout)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("session", type=Path)
    ap.add_argument("--against", required=True, help="the other revision (any git commit-ish)")
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--loads", type=int, default=5)
    args = ap.parse_args()
    session = args.session.resolve()
    with checkout(args.against) as other:
        trees = {"this tree": REPO, args.against: other}
        medians: dict[str, list[float]] = {name: [] for name in trees}
        sizes = {}
        for rep in range(args.reps):
            for name, tree in trees.items():
                r = timed(tree, session, args.loads)
                medians[name].append(r["median"])
                sizes[name] = (r["imu"], r["joints"])
                print(f"  run {rep + 1}: {name} {r['median']:.3f} s", file=sys.stderr, flush=True)
    if len(set(sizes.values())) != 1:
        raise SystemExit(f"error: the trees read different sessions: {sizes}")
    imu, joints = sizes["this tree"]
    print(
        f"load_session({args.session.name}): {imu} IMU samples, {joints} joint states; "
        f"CPU s per load (median of {args.loads})"
    )
    print("| tree | " + " | ".join(f"run {i + 1}" for i in range(args.reps)) + " | median |")
    print("|---|" + "---|" * (args.reps + 1))
    for name, values in medians.items():
        print(f"| {name} | " + " | ".join(f"{v:.3f}" for v in values) + f" | {statistics.median(values):.3f} |")
    ratio = statistics.median(medians["this tree"]) / statistics.median(medians[args.against])
    print(f"\nratio this tree / {args.against}: {ratio:.2f}")


if __name__ == "__main__":
    main()
