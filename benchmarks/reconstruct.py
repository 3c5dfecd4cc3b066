"""Reconstruction cost and accuracy from 15 to 20,000 contacts (issue 7). Prints a markdown table.

Each configuration runs in its own process, so that its peak memory (RSS) is its own. Per row: the GPIS
path that ran (dense / local experts), fit time, meshing time (coarse-to-fine grid + marching cubes),
total, peak RSS, Chamfer-L1 against the true surface. For the dense reference (the posterior mean
computed plainly, k_*(x)^T alpha with the full cross-covariance, on every grid node, as GPIS.md
describes) a subset of nodes is timed and the whole grid extrapolated; its mesh is compared with ours
(symmetric mean point-to-surface distance, in cells). Where both fit, local experts are compared with the
exact dense solution the same way.

    python benchmarks/reconstruct.py             # the full table (about 10-15 minutes on 2 cores)
    python benchmarks/reconstruct.py --quick     # N <= 1000, res <= 128
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import trimesh

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # the fixtures in tests/support
LONGEST = 0.15  # m, the shapes' longest side (tests/support/shapes.py)
REFERENCE_NODES = 4000  # grid nodes timed for the plain dense reference


def chamfer_to_truth(mesh: trimesh.Trimesh, truth: trimesh.Trimesh) -> float:
    from hapticli.evaluation.metrics import Directed, surface_metrics
    from hapticli.evaluation.sampling import sample_surface

    a, b = sample_surface(mesh, 100_000, 1), sample_surface(truth, 100_000, 2)
    return surface_metrics(Directed.between(a, b), Directed.between(b, a)).chamfer_l1


def run_one(name: str, n: int, res: int, method: str, reference: bool, compare_dense: bool) -> dict:
    from support.shapes import load_shape

    from hapticli.evaluation.metrics import mean_surface_gap
    from hapticli.gpis import covariance
    from hapticli.meshing.grid import Grid, sample_dense
    from hapticli.meshing.surface import box_around, mesh_field, surface_from_values
    from hapticli.reconstruction import ReconstructOptions, choose_method, fit_model

    truth = load_shape(name).mesh
    points, faces = trimesh.sample.sample_surface(truth, n, seed=7)
    normals = truth.face_normals[faces]
    opts = ReconstructOptions(resolution=res, method=method)
    path = choose_method(n, 3, True, method)
    t0 = time.perf_counter()
    model = fit_model(points, normals, opts, None)
    t1 = time.perf_counter()
    mesh, grid, evaluated = mesh_field(model, points, res)
    t2 = time.perf_counter()
    row = {
        "shape": name,
        "n": n,
        "res": res,
        "method": path,
        "fit": t1 - t0,
        "mesh": t2 - t1,
        "total": t2 - t0,
        "evaluated": evaluated,
        "nodes": int(np.prod(grid.shape)),
        "h": grid.h,
        "chamfer": chamfer_to_truth(mesh, truth),
    }
    if reference and path == "dense":
        idx = np.random.default_rng(0).choice(row["nodes"], size=min(REFERENCE_NODES, row["nodes"]), replace=False)
        index = np.stack(np.unravel_index(idx, grid.shape), axis=1)
        xn = model.frame.to_model(grid.nodes(index))
        t = time.perf_counter()
        kx = covariance.prediction_cross(model.kernel, xn, model.Xv, model.Xg, "value")
        plain = model.frame.value_scale * (kx @ model.alpha + model.prior.value(xn))
        per_node = (time.perf_counter() - t) / len(xn)
        row["reference_total"] = row["fit"] + per_node * row["nodes"]
        row["reference_extrapolated"] = len(xn) < row["nodes"]
        row["reference_value_diff"] = float(np.abs(plain - model(grid.nodes(index))).max())
        if row["nodes"] <= 140**3 and n <= 1000:  # every node evaluated (fast kernel), then marching cubes
            lo, hi = box_around(points)
            full = Grid.around(lo, hi, res)
            dense_mesh = surface_from_values(sample_dense(model, full), full)
            row["reference_gap_cells"] = mean_surface_gap(mesh, dense_mesh) / grid.h
    if compare_dense and path == "local":
        exact = fit_model(points, normals, ReconstructOptions(resolution=res, method="dense"), None)
        exact_mesh, _, _ = mesh_field(exact, points, res)
        row["local_vs_exact_cells"] = mean_surface_gap(mesh, exact_mesh) / grid.h
    row["peak_rss_gib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
    return row


def fmt(row: dict) -> str:
    ref = ""
    if "reference_total" in row:
        star = "*" if row["reference_extrapolated"] else ""
        ref = f"{row['reference_total']:.1f}{star} | {row['reference_total'] / row['total']:.0f}x"
    else:
        ref = "- | -"
    gap = f"{row['reference_gap_cells']:.3f}" if "reference_gap_cells" in row else "-"
    loc = f"{row['local_vs_exact_cells']:.3f}" if "local_vs_exact_cells" in row else "-"
    return (
        f"| {row['shape']} | {row['n']} | {row['res']} | {row['method']} | {row['fit']:.2f} | {row['mesh']:.2f} | "
        f"{row['total']:.2f} | {row['evaluated'] / row['nodes']:.1%} | {row['peak_rss_gib']:.2f} | "
        f"{row['chamfer'] * 1e3:.2f} ({row['chamfer'] / LONGEST:.2%}) | {ref} | {gap} | {loc} |"
    )


HEADER = (
    "| shape | N | res | path | fit s | mesh s | total s | nodes evaluated | peak RSS GiB | Chamfer-L1 mm (% side) "
    "| dense reference s | speed-up | mesh vs reference (cells) | local vs exact (cells) |\n"
    "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="N <= 1000 and res <= 128 only")
    ap.add_argument("--one", nargs=3, metavar=("SHAPE", "N", "RES"), help=argparse.SUPPRESS)
    ap.add_argument("--method", default="auto")
    ap.add_argument("--sizes", help="comma-separated contact counts (default 15,100,1000,5000,20000)")
    ap.add_argument("--resolutions", help="comma-separated grid resolutions (default 64,128,256)")
    ap.add_argument("--shapes", default="sphere,mustard bottle", help="comma-separated shapes")
    args = ap.parse_args()
    if args.one:
        name, n, res = args.one[0], int(args.one[1]), int(args.one[2])
        # the exact dense solution of thousands of contacts is itself minutes of work: compare at res 128 only
        print(json.dumps(run_one(name, n, res, args.method, n <= 5000, compare_dense=n <= 5000 and res == 128)))
        return
    sizes = [15, 100, 1000] if args.quick else [15, 100, 1000, 5000, 20000]
    if args.sizes:
        sizes = [int(v) for v in args.sizes.split(",")]
    resolutions = [64, 128] if args.quick else [64, 128, 256]
    if args.resolutions:
        resolutions = [int(v) for v in args.resolutions.split(",")]
    shapes = args.shapes.split(",")
    configs = [(s, n, r, "auto") for s in shapes for n in sizes for r in resolutions]
    configs += [] if args.quick else [("mustard bottle", 5000, 128, "local"), ("mustard bottle", 2000, 128, "local")]
    print(HEADER)
    for name, n, res, method in configs:
        print(f"running {name} N={n} res={res} ({method}) ...", file=sys.stderr, flush=True)
        proc = subprocess.run(
            [sys.executable, __file__, "--one", name, str(n), str(res), "--method", method],
            capture_output=True,
            text=True,
        )
        if proc.returncode != 0:
            reason = (proc.stderr.strip().splitlines() or [f"exit code {proc.returncode}"])[-1]
            print(f"| {name} | {n} | {res} | failed: {reason} |", flush=True)
            continue
        print(fmt(json.loads(proc.stdout.strip().splitlines()[-1])), flush=True)
    print(
        "\n* extrapolated from a timed subset of the grid. The dense reference counts its fit plus the plain "
        "posterior mean on every node (marching cubes excluded). Timings from one run on this machine."
    )


if __name__ == "__main__":
    main()
