"""CPU of lock-step recordings, this tree against another revision, interleaved in one run.

Absolute timings on a shared 2-core VM drift by +-15% from run to run, more than most single changes
save, so speed work is judged by this ratio. Each repetition records the same session with both trees,
one after the other (`hapticli -q record --sim OBJ --lockstep --seed S`, in its own process with the tree
first on the import path); a process's user + system CPU is measured, start-up included. The sessions are
also compared message by message: a change meant to be a pure speed-up must leave them identical (the
final event only reports wall-clock time).

    python benchmarks/record_ab.py --against REV [--object stairs] [--contacts N] [--seed 0] [--reps 3]

Prints one row per tree (CPU of each repetition, median) and the ratio of the medians.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import resource
import statistics
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

from mcap.reader import make_reader

REPO = Path(__file__).resolve().parents[1]


def record(tree: Path, out: Path, obj: str, seed: int, contacts: int | None) -> float:
    """CPU seconds (user + system) of one recording with `tree`'s code."""
    cmd = [
        sys.executable,
        "-m",
        "hapticli",
        "-q",
        "record",
        "--sim",
        obj,
        "--lockstep",
        "--seed",
        str(seed),
        "-o",
        str(out),
    ]
    cmd += [] if contacts is None else ["--contacts", str(contacts)]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    env = {**os.environ, "PYTHONPATH": str(tree)}
    done = subprocess.run(cmd, cwd=tree, env=env, stdout=subprocess.DEVNULL)
    if done.returncode != 0:
        raise SystemExit(f"error: recording with {tree} failed (exit {done.returncode}; its error is above)")
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime


@contextlib.contextmanager
def checkout(rev: str) -> Iterator[Path]:
    """A detached worktree of `rev` in a temporary directory, removed afterwards."""
    known = subprocess.run(
        ["git", "-C", str(REPO), "rev-parse", "--verify", "--quiet", f"{rev}^{{commit}}"], capture_output=True
    )
    if known.returncode != 0:
        raise SystemExit(f"error: --against {rev!r}: not a commit of {REPO}")
    with tempfile.TemporaryDirectory(prefix="hapticli-ab-") as tmp:
        other = Path(tmp) / "other"
        subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", "-q", str(other), rev], check=True)
        try:
            yield other
        finally:
            subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(other)], check=True)


def messages(path: Path) -> list[tuple[str, int, bytes]]:
    with open(path, "rb") as f:
        return [(c.topic, m.log_time, m.data) for _, c, m in make_reader(f).iter_messages(log_time_order=False)]


def differing(a: Path, b: Path) -> int:
    """Messages that differ between two sessions, leaving out the final event (its text has wall time)."""
    ma, mb = messages(a), messages(b)
    if len(ma) != len(mb):
        return abs(len(ma) - len(mb)) + sum(x != y for x, y in zip(ma, mb, strict=False))
    return sum(x != y for x, y in zip(ma[:-1], mb[:-1], strict=True))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--against", required=True, help="the other revision (any git commit-ish)")
    ap.add_argument("--object", default="stairs")
    ap.add_argument("--contacts", type=int, help="rays to plan (default: the paper's count for the object)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--reps", type=int, default=3)
    args = ap.parse_args()
    with checkout(args.against) as other, tempfile.TemporaryDirectory(prefix="hapticli-ab-") as tmp:
        trees = {"this tree": REPO, args.against: other}
        cpu: dict[str, list[float]] = {name: [] for name in trees}
        for rep in range(args.reps):
            for k, (name, tree) in enumerate(trees.items()):
                cpu[name].append(record(tree, Path(tmp) / f"{rep}_{k}.mcap", args.object, args.seed, args.contacts))
                print(f"  run {rep + 1}: {name} {cpu[name][-1]:.2f} s", file=sys.stderr, flush=True)
        diff = differing(Path(tmp) / "0_0.mcap", Path(tmp) / "0_1.mcap")
    print(f"lock-step `record --sim {args.object} --seed {args.seed}`, CPU seconds (user + system) per run:")
    print("| tree | " + " | ".join(f"run {i + 1}" for i in range(args.reps)) + " | median |")
    print("|---|" + "---|" * (args.reps + 1))
    for name, values in cpu.items():
        print(f"| {name} | " + " | ".join(f"{v:.2f}" for v in values) + f" | {statistics.median(values):.2f} |")
    ratio = statistics.median(cpu["this tree"]) / statistics.median(cpu[args.against])
    same = "identical" if diff == 0 else f"differ in {diff} messages"
    print(f"\nratio this tree / {args.against}: {ratio:.2f}; sessions {same}")


if __name__ == "__main__":
    main()
