"""Whole commands at large N: `hapticli reconstruct contacts.ply -o mesh.stl` against Open3D's screened
Poisson run the way a user would script it (read the same PLY, reconstruct, write an STL), issue 14.

benchmarks/peers.py times the methods inside one process; a user times commands. Both sides here start
a fresh Python, import their library, read the contacts file, reconstruct and write the mesh; the runs
alternate (hapticli, Poisson, Poisson, hapticli, ...) so that a shared machine's changing load reaches
both sides' runs. The table gives each side's median wall time, their ratio, their CPU time (user +
system, every thread: what the run cost the machine), and the Chamfer-L1 of the meshes they wrote
(scored as benchmarks/peers.py scores, so the two tables agree). Load slows the two sides unlike each
other (Poisson's threads, hapticli's start-up), so the load average the runs started under is printed.

With --baseline DIR (another checkout's source, e.g. `git archive main hapticli | tar -x -C DIR`) that
hapticli is timed too, in the same alternation, so that a change's gain is measured under the same load.

Needs the peers extra (`pip install .[peers]`). Usage:

    nice python benchmarks/peers_command.py [--contacts 10000] [--depth 8] [--repeats 2] [--shapes ...]
        [--baseline DIR]

Prints a Markdown table on stdout, progress on stderr.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import trimesh

sys.path.insert(0, str(Path(__file__).resolve().parent))
from peers import Shape, Trial, contacts_for, load_shapes, procedural_shapes, score
from support.shapes import SHAPE_NAMES

from hapticli.io.contacts import Contacts, write_contacts

# Open3D's wheel links libusb, which a bare machine lacks: load libusb-package's copy first (as peers.py does)
POISSON_SCRIPT = """
import ctypes, sys
import libusb_package
ctypes.CDLL(str(libusb_package.get_library_path()), mode=ctypes.RTLD_GLOBAL)
import open3d as o3d
cloud = o3d.io.read_point_cloud(sys.argv[1])
mesh, _ = o3d.geometry.TriangleMesh.create_from_point_cloud_poisson(cloud, depth=int(sys.argv[3]))
mesh.compute_triangle_normals()
assert o3d.io.write_triangle_mesh(sys.argv[2], mesh)
"""


def hapticli_command(contacts: Path, mesh: Path, depth: int) -> list[str]:
    return [sys.executable, "-m", "hapticli", "reconstruct", str(contacts), "-o", str(mesh)]


def poisson_command(contacts: Path, mesh: Path, depth: int) -> list[str]:
    return [sys.executable, "-c", POISSON_SCRIPT, str(contacts), str(mesh), str(depth)]


COMMANDS = {"hapticli": hapticli_command, "Poisson": poisson_command}


def timed(command: list[str], where: Path, source: Path | None) -> tuple[float, float]:
    """Wall time and CPU time (user + system, all threads) of one run of the command, started in `where`
    (not this checkout, which `python -m` would put first on the path), hapticli imported from `source`."""
    env = {**os.environ, "PYTHONPATH": str(source)} if source else None
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=where, env=env)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def time_shape(
    shape: Shape, args: argparse.Namespace, sources: dict[str, Path | None], tmp: Path, loads: list[float]
) -> tuple[dict[str, tuple[float, float]], dict[str, float]]:
    """Every command's median wall and CPU time on the shape's contacts (alternating runs), and the
    Chamfer-L1 of the mesh each wrote."""
    sampled = contacts_for(shape, str(args.contacts))
    ply = tmp / "contacts.ply"
    write_contacts(ply, Contacts(sampled.points, sampled.normals))
    seconds: dict[str, list[float]] = {name: [] for name in sources}
    cpu: dict[str, list[float]] = {name: [] for name in sources}
    order = list(sources)
    for r in range(args.repeats):
        for name in order if r % 2 == 0 else order[::-1]:
            print(f"{shape.name}, {args.contacts} contacts, {name} (run {r + 1}) ...", file=sys.stderr)
            loads.append(os.getloadavg()[0])
            command = COMMANDS.get(name, hapticli_command)(ply, tmp / f"{name}.stl", args.depth)
            wall, used = timed(command, tmp, sources[name])
            seconds[name].append(wall)
            cpu[name].append(used)
    chamfer = {}
    for name in sources:
        trial = Trial(shape.name, str(args.contacts), name, 0.0, "ok")
        score(trial, trimesh.load_mesh(tmp / f"{name}.stl"), shape, args.samples)
        chamfer[name] = trial.chamfer
    median = {name: (statistics.median(seconds[name]), statistics.median(cpu[name])) for name in sources}
    return median, chamfer


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--contacts", type=int, default=10_000)
    parser.add_argument("--depth", type=int, default=8, help="Poisson octree depth (default 8)")
    parser.add_argument("--repeats", type=int, default=2, help="runs of each command per shape (default 2)")
    shapes = [*SHAPE_NAMES, *procedural_shapes()]
    parser.add_argument("--shapes", nargs="+", choices=shapes, default=shapes, metavar="SHAPE")
    parser.add_argument("--samples", type=int, default=100_000, help="surface samples per score (default 100k)")
    parser.add_argument("--baseline", type=Path, help="another checkout's source directory: its hapticli timed too")
    args = parser.parse_args()
    sources: dict[str, Path | None] = {"hapticli": Path(__file__).resolve().parents[1], "Poisson": None}
    if args.baseline:
        sources["baseline"] = args.baseline.resolve()
    extra = " baseline Chamfer-L1 % | baseline [s] | hapticli / baseline |" if args.baseline else ""

    rows, ratios, gains, loads = [], [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        for shape in load_shapes(args.shapes):
            median, chamfer = time_shape(shape, args, sources, Path(tmp), loads)
            (h, hc), (p, pc) = median["hapticli"], median["Poisson"]
            ratios.append(h / p)
            row = (
                f"| {shape.name} | {chamfer['hapticli']:.3f} | {chamfer['Poisson']:.3f} | {h:.2f} | {p:.2f} "
                f"| {h / p:.2f} | {hc:.2f} | {pc:.2f} |"
            )
            if args.baseline:
                b = median["baseline"][0]
                gains.append(h / b)
                row += f" {chamfer['baseline']:.3f} | {b:.2f} | {h / b:.2f} |"
            rows.append(row)
    print(f"Whole commands on {args.contacts} contacts (exact normals), median of {args.repeats} alternating runs:\n")
    print(
        f"| shape | hapticli Chamfer-L1 % | Poisson depth {args.depth} Chamfer-L1 % | hapticli [s] "
        f"| Poisson [s] | time ratio | hapticli CPU [s] | Poisson CPU [s] |{extra}"
    )
    print("|---|---|---|---|---|---|---|---|" + "---|" * extra.count("|"))
    print("\n".join(rows))
    print(f"\nmedian time ratio hapticli / Poisson depth {args.depth}: {statistics.median(ratios):.2f}")
    if args.baseline:
        print(f"median time ratio hapticli / baseline ({args.baseline}): {statistics.median(gains):.2f}")
    # the machine's other work slows both sides, not alike (Poisson's threads, hapticli's start-up): say how busy
    print(f"load average (1 min) before the runs: {min(loads):.1f}-{max(loads):.1f} on {os.cpu_count()} cores")


if __name__ == "__main__":
    main()
