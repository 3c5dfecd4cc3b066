"""How much session time a SIGKILLed recorder loses, on both simulated benches.

A child process records the default stairs plan (as `record --sim stairs` does) and prints its bench's
session clock every 2 ms of wall time. Once that clock has run a random 5-60 s, the child is frozen
(SIGSTOP), the clock lines already printed are read (the last one is the session time at the freeze, less
at most 2 ms of wall time), the child is killed (SIGKILL), and `hapticli recover` saves what is on disk.
The loss is that session time minus the newest message stamp saved; the session writer promises at most
its FLUSH_PERIOD (0.25 s) plus the recorder's own queue. A kill that comes after the recorder stopped on
its own (a drive fault on an overloaded machine) measures nothing and is reported as such.

    python benchmarks/kill_loss.py [--kills 5] [--bench lockstep|realtime|both] [--seed 0]

Prints one row per kill and the largest loss per bench.
"""

from __future__ import annotations

import argparse
import os
import random
import select
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

from mcap.reader import make_reader

REPO = Path(__file__).resolve().parents[1]
REPORT_PERIOD = 0.002  # s of wall time between the child's clock lines

CHILD = """
import sys, threading, time
from hapticli.config.arm import load_arm
from hapticli.record.benches import record_simulated
from hapticli.record.spread import spread_rays
from hapticli.sim.config import load_sim_config
from hapticli.sim.world import object_in_base

path, lockstep, seed, period = sys.argv[1], sys.argv[2] == "lockstep", int(sys.argv[3]), float(sys.argv[4])
arm = load_arm("planar4")
sim = load_sim_config(None, seed=seed, overrides={"object": {"name": "stairs"}, "lockstep": lockstep},
                      arm_defaults=arm.sim_defaults)
mesh = object_in_base(sim)
recording = threading.Event()

def report(bench):
    while not recording.is_set():
        print(repr(bench.clock.now()), flush=True)
        time.sleep(period)
    print("end", flush=True)

record_simulated(path, arm, sim, mesh, spread_rays(mesh, arm, 15, seed, sim.approach_speed),
                 during=lambda bench: threading.Thread(target=report, args=(bench,), daemon=True).start())
recording.set()
time.sleep(60)  # wait to be killed: the parent measures a recorder that was still recording
"""


class RecordingEnded(RuntimeError):
    """The recorder stopped (a drive fault on an overloaded machine, say) before it could be killed."""


def kill_once(bench: str, at: float, workdir: Path, seed: int = 0) -> tuple[float, float]:
    """Kill the recorder once its session clock has run `at` seconds: (session time when it was killed,
    newest stamp that `recover` saved), in seconds since the clock's first line."""
    out, fixed = workdir / f"{bench}.mcap", workdir / f"{bench}_fixed.mcap"
    for p in (out, fixed):
        p.unlink(missing_ok=True)
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    args = [sys.executable, "-c", CHILD, str(out), bench, str(seed), str(REPORT_PERIOD)]
    child = subprocess.Popen(args, stdout=subprocess.PIPE, env=env)
    assert child.stdout is not None
    text, first, last = b"", None, None
    while last is None or last - first < at:
        if select.select([child.stdout], [], [], 1.0)[0]:
            data = os.read(child.stdout.fileno(), 65536)
            text += data
            if not data or b"end" in text:
                child.kill()
                raise RecordingEnded(f"the {bench} recording ended before {at:.1f} s (exit {child.wait()})")
            if b"\n" in text:
                last = float(text[: text.rindex(b"\n")].rsplit(b"\n", 1)[-1])
                first = float(text.split(b"\n", 1)[0]) if first is None else first
    child.send_signal(signal.SIGSTOP)  # frozen: what it printed is what it did
    while select.select([child.stdout], [], [], 0.2)[0] and (data := os.read(child.stdout.fileno(), 65536)):
        text += data
    child.send_signal(signal.SIGKILL)
    child.wait()
    if b"end" in text:
        raise RecordingEnded(f"the {bench} recording ended before the kill (a fault? see its messages above)")
    last = float(text[: text.rindex(b"\n")].rsplit(b"\n", 1)[-1])
    done = subprocess.run(
        [sys.executable, "-m", "hapticli", "-q", "recover", str(out), "-o", str(fixed)], env=env, capture_output=True
    )
    if done.returncode != 0:
        raise RuntimeError(f"recover failed: {done.stderr.decode()}")
    with open(fixed, "rb") as f:
        newest = max(m.log_time for _, _, m in make_reader(f).iter_messages(log_time_order=False))
    return last - first, newest / 1e9 - first


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kills", type=int, default=5, help="kills per bench")
    ap.add_argument("--bench", choices=("lockstep", "realtime", "both"), default="both")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    benches = ("lockstep", "realtime") if args.bench == "both" else (args.bench,)
    rng = random.Random(args.seed)
    print("| bench | kill after (session s) | session time at kill (s) | newest saved (s) | lost (s) |")
    print("|---|---|---|---|---|")
    worst = {}
    with tempfile.TemporaryDirectory() as tmp:
        for bench in benches:
            for _ in range(args.kills):
                at = rng.uniform(5.0, 60.0)
                try:
                    killed, saved = kill_once(bench, at, Path(tmp), args.seed)
                except RecordingEnded as exc:
                    print(f"| {bench} | {at:.2f} | {exc} | | |", flush=True)
                    continue
                worst[bench] = max(worst.get(bench, 0.0), killed - saved)
                print(f"| {bench} | {at:.2f} | {killed:.3f} | {saved:.3f} | {killed - saved:.3f} |", flush=True)
    for bench, loss in worst.items():
        print(f"{bench}: at most {loss:.3f} s of session time lost over {args.kills} kills")


if __name__ == "__main__":
    main()
