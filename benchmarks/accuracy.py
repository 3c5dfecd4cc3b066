"""Chamfer-L1 of GPIS reconstructions of known shapes: with and without normals, 15 and 100 contacts.

The experiment of tests/test_gpis_accuracy.py (tests/support/shapes.py: the same shapes at 0.15 m, the same
contact sets), here at full settings everywhere: the default resolution and 100k samples, also for the sparse
sets the tests score cheaper. Prints a Markdown table on stdout (errors in % of the longest side and in mm;
15 contacts as mean ± standard deviation over the sets), progress on stderr. Usage:

    PYTHONPATH=. python benchmarks/accuracy.py [--sets 5] [--resolution 128] [--samples 100000]

Set HAPTICLI_SHARED to the folder holding meshes/ if it is not beside the checkout.
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

from hapticli.cli.common import progress
from hapticli.errors import HapticliError
from hapticli.reconstruction import ReconstructOptions

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # the fixtures in tests/support
from support.shapes import LONGEST_SIDE, SHAPE_NAMES, KnownShape, Recovery, load_shape, recover

SPARSE, DENSE = 15, 100
TIMING_RUNS = 3


def cell(errors: list[float], side: float) -> str:
    """'0.34 % (0.51 mm)', or with a spread '0.34 ± 0.06 % (0.51 ± 0.08 mm)' for several sets."""
    mean = statistics.fmean(errors)
    if len(errors) == 1:
        return f"{100 * mean / side:.2f} % ({1e3 * mean:.2f} mm)"
    sd = statistics.stdev(errors)
    return f"{100 * mean / side:.2f} ± {100 * sd / side:.2f} % ({1e3 * mean:.2f} ± {1e3 * sd:.2f} mm)"


def trial(
    shape: KnownShape, count: int, index: int, normals: bool, args: argparse.Namespace, notes: list[str]
) -> Recovery | None:
    """One recovery; a failure or an output that is not one closed piece goes into the notes."""
    what = f"{shape.name}, {count} contacts, set {index}, {'normals' if normals else 'positions only'}"
    try:
        rec = recover(shape, shape.contacts(count, index), normals, args.resolution, args.samples)
    except HapticliError as exc:
        notes.append(f"{what}: failed ({exc})")
        return None
    if not rec.mesh.is_watertight or rec.components != 1:
        closed = "watertight" if rec.mesh.is_watertight else "NOT watertight"
        notes.append(f"{what}: {rec.components} component(s), {closed}")
    return rec


def errors_of(recoveries: list[Recovery | None]) -> list[float]:
    return [r.chamfer_l1 for r in recoveries if r is not None]


def row(shape: KnownShape, args: argparse.Namespace, notes: list[str]) -> tuple[str, list[float]]:
    """The table row of one shape, and the wall times of its timed reconstructs."""
    side = shape.longest_side
    cells, means = [], {}
    for normals in (True, False):
        sparse = errors_of([trial(shape, SPARSE, k, normals, args, notes) for k in range(args.sets)])
        means[normals] = statistics.fmean(sparse) if sparse else float("nan")
        cells.append(cell(sparse, side) if sparse else "failed")
    ratio = f"{means[True] / means[False]:.2f}"
    timed = [trial(shape, DENSE, 0, True, args, notes) for _ in range(TIMING_RUNS)]
    dense_without = trial(shape, DENSE, 0, False, args, notes)
    seconds = [r.seconds for r in timed if r is not None]
    dense = [
        cell(errors_of(timed[:1]), side) if timed[0] else "failed",
        cell(errors_of([dense_without]), side) if dense_without else "failed",
    ]
    time_cell = f"{statistics.median(seconds):.2f}" if seconds else "failed"
    edges = "sharp" if shape.sharp else "smooth"
    return f"| {shape.name} | {edges} | {' | '.join(cells)} | {ratio} | {' | '.join(dense)} | {time_cell} |", seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sets", type=int, default=5, help=f"random sets of {SPARSE} contacts per shape (default 5)")
    parser.add_argument("--resolution", type=int, default=ReconstructOptions.resolution, help="grid cells (default)")
    parser.add_argument("--samples", type=int, default=100_000, help="surface samples per Chamfer-L1 (default 100k)")
    parser.add_argument("--shapes", nargs="+", choices=SHAPE_NAMES, default=list(SHAPE_NAMES), metavar="SHAPE")
    args = parser.parse_args()
    if args.sets < 2:
        parser.error("--sets must be at least 2 (the table gives a spread)")

    lines, notes, seconds = [], [], []
    for name in args.shapes:
        progress(f"{name} ...")
        shape = load_shape(name)
        line, timed = row(shape, args, notes)
        lines.append(line)
        seconds += timed

    print(
        f"Chamfer-L1 (Occupancy Networks, {args.samples} samples per surface) in % of the longest side "
        f"({LONGEST_SIDE:g} m) and mm; GPIS thin-plate, resolution {args.resolution}; "
        f"{SPARSE} contacts: mean ± sd over {args.sets} sets.\n"
    )
    print(
        f"| shape | edges | {SPARSE} with normals | {SPARSE} positions only | ratio | {DENSE} with normals "
        f"| {DENSE} positions only | reconstruct {DENSE} [s] |"
    )
    print("|---|---|---|---|---|---|---|---|")
    print("\n".join(lines))
    if seconds:
        print(
            f"\nOne reconstruct of {DENSE} contacts with normals at resolution {args.resolution}: median "
            f"{statistics.median(seconds):.2f} s (per shape: median of {TIMING_RUNS}; overall over every run)."
        )
    if notes:
        print("\nOutputs that are not one closed piece, or failed:")
    for note in notes:
        print(f"- {note}")


if __name__ == "__main__":
    main()
