"""The default simulated sessions and their contacts, this tree against another revision, topic by topic.

A restructuring must leave what the recorder writes and what the detector finds unchanged. For each object
both trees record `hapticli -q record --sim OBJ --lockstep --seed S` (each in its own process, with its
own code first on the import path) and detect the contacts of their own session (`hapticli detect -o
contacts.ply`); the table lists per topic how many messages each session has and how many of them are the
same bytes at the same log time, then whether the two contact files are byte for byte the same. The
/events topic carries wall-clock time in its final message and is expected to differ where event texts or
fields changed; the sensor and joint topics, the ground truth and the contacts must not.

    python benchmarks/session_ab.py --against REV [--objects stairs,halfpipe] [--seed 0] [--keep DIR]

Exit status 1 when an IMU, joint or ground-truth topic or the contacts differ.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from collections import defaultdict
from pathlib import Path

from mcap.reader import make_reader
from record_ab import REPO, checkout, record

MUST_MATCH = ("/fingertip/imu", "/fingertip/linear_acceleration", "/fingertip/gravity", "/joint_states")
MUST_MATCH += ("/ground_truth/contacts", "/fingertip/calibration")


def by_topic(path: Path) -> dict[str, list[tuple[int, bytes]]]:
    """Every message of a session as (log time, bytes), per topic, in file order."""
    topics: dict[str, list[tuple[int, bytes]]] = defaultdict(list)
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages(log_time_order=False):
            topics[channel.topic].append((message.log_time, message.data))
    return topics


def detect(tree: Path, session: Path, out: Path) -> bytes:
    """The contacts file `tree`'s detector writes for `session`."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    cmd = [sys.executable, "-m", "hapticli", "-q", "detect", str(session), "-o", str(out)]
    done = subprocess.run(cmd, cwd=tree, env=env, stdout=subprocess.DEVNULL)
    if done.returncode != 0:
        raise SystemExit(f"error: detect with {tree} failed (exit {done.returncode}; its error is above)")
    return out.read_bytes()


def compare(obj: str, this: Path, other: Path, contacts: tuple[bytes, bytes]) -> bool:
    """Print one object's rows; True when everything that must match does."""
    a, b = by_topic(this), by_topic(other)
    good = True
    for topic in sorted(set(a) | set(b)):
        x, y = a.get(topic, []), b.get(topic, [])
        same = sum(p == q for p, q in zip(x, y, strict=False))
        verdict = "identical" if x == y else f"{max(len(x), len(y)) - same} differ"
        if x != y and topic in MUST_MATCH:
            good = False
            verdict += " (must match)"
        print(f"| {obj} | {topic} | {len(x)} | {len(y)} | {same} | {verdict} |")
    equal = contacts[0] == contacts[1]
    good &= equal
    verdict = "identical" if equal else "differ (must match)"
    print(
        f"| {obj} | contacts.ply (each tree's detector) | {len(contacts[0])} B | {len(contacts[1])} B | | {verdict} |"
    )
    return good


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--against", required=True, help="the other revision (any git commit-ish)")
    ap.add_argument("--objects", default="stairs,halfpipe")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--keep", type=Path, help="copy the sessions and contacts into this directory")
    args = ap.parse_args()
    good = True
    with checkout(args.against) as other, tempfile.TemporaryDirectory(prefix="hapticli-ab-") as tmp:
        trees = {"this": REPO, "other": other}
        print(f"`record --sim OBJ --lockstep --seed {args.seed}`: this tree against {args.against}")
        print(f"| object | topic | this | {args.against} | same | verdict |")
        print("|---|---|---|---|---|---|")
        for obj in args.objects.split(","):
            sessions, contacts = {}, {}
            for name, tree in trees.items():
                sessions[name] = Path(tmp) / f"{obj}_{name}.mcap"
                record(tree, sessions[name], obj, args.seed, None)
                contacts[name] = detect(tree, sessions[name], Path(tmp) / f"{obj}_{name}_contacts.ply")
                print(f"  {obj}: recorded and detected with {name} tree", file=sys.stderr, flush=True)
            good &= compare(obj, sessions["this"], sessions["other"], (contacts["this"], contacts["other"]))
        if args.keep is not None:
            args.keep.mkdir(parents=True, exist_ok=True)
            for f in Path(tmp).iterdir():
                shutil.copy2(f, args.keep / f.name)
    print("\nall sensor, joint and ground-truth messages and the contacts identical" if good else "\nDIFFERENT")
    sys.exit(0 if good else 1)


if __name__ == "__main__":
    main()
