"""Start-up time of `hapticli --version`, `--help`, every `COMMAND --help` and a shell completion, as
ratios to `python -c "import numpy, click"` measured in the same run (issue 16: at most 2x).

Every command is run --runs times, round-robin with the baseline, so that the load of a shared machine
falls on all of them alike; the table gives the median wall time of each and its ratio to the baseline's.

    python benchmarks/startup.py [--runs 7]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

from hapticli.cli.main import COMMANDS

BASELINE = "python -c 'import numpy, click'"
COMPLETION = {"_HAPTICLI_COMPLETE": "bash_complete", "COMP_WORDS": "hapticli reconstruct --ker", "COMP_CWORD": "2"}


def hapticli_command() -> list[str]:
    """The console script beside this Python (what a user runs), else `python -m hapticli`."""
    script = Path(sys.executable).with_name("hapticli")
    return [str(script)] if script.exists() else [sys.executable, "-m", "hapticli"]


def cases() -> dict[str, tuple[list[str], dict[str, str]]]:
    """label -> (argv, extra environment)."""
    tool = hapticli_command()
    table = {BASELINE: ([sys.executable, "-c", "import numpy, click"], {})}
    table["hapticli --version"] = ([*tool, "--version"], {})
    table["hapticli --help"] = ([*tool, "--help"], {})
    for name in COMMANDS:
        table[f"hapticli {name} --help"] = ([*tool, name, "--help"], {})
    table["completion: hapticli reconstruct --ker<TAB>"] = (tool, COMPLETION)
    return table


def wall_time(argv: list[str], env: dict[str, str]) -> float:
    started = time.perf_counter()
    subprocess.run(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env={**os.environ, **env}, check=True)
    return time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=7, help="runs of each command (the median is reported)")
    args = parser.parse_args()
    table = cases()
    times: dict[str, list[float]] = {label: [] for label in table}
    for argv, env in table.values():  # one warm-up each: the first run reads the files from disk
        wall_time(argv, env)
    for _ in range(args.runs):
        for label, (argv, env) in table.items():
            times[label].append(wall_time(argv, env))
    base = statistics.median(times[BASELINE])
    print(f"| command (median of {args.runs} runs) | s | ratio to {BASELINE} |")
    print("|---|---:|---:|")
    for label, samples in times.items():
        median = statistics.median(samples)
        print(f"| `{label}` | {median:.3f} | {median / base:.2f} |")
    worst = max((statistics.median(s) / base, label) for label, s in times.items() if label != BASELINE)
    print(f"\nworst: {worst[0]:.2f}x ({worst[1]}); target <= 2x")


if __name__ == "__main__":
    main()
