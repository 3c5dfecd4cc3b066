"""hapticli's reconstruction side by side with the methods a user would pick instead (issue 14).

Peers, run as shared/design/PEERS.md describes:
- Open3D screened Poisson (TriangleMesh.create_from_point_cloud_poisson) at depth 6, 7 and 8, untrimmed;
- the Carr et al. 2001 RBF: scipy.interpolate.RBFInterpolator, thin-plate spline (and `linear`, the 3-D
  biharmonic Carr used), degree 1, the contacts at 0 and off-surface points p +- eps n at +-eps with eps = 1 %
  of the bounding box;
- GPyTorch: an exact GP with derivative observations, ConstantMeanGrad + ScaleKernel(RBFKernelGrad), a 4-task
  Gaussian likelihood, float64, inputs scaled to [-1, 1], hyperparameters by Adam (lr 0.1, 300 iterations) on
  the exact marginal likelihood; f = 0 on the contacts, grad f = the normal. The grid is evaluated with the
  closed-form posterior mean from its fitted hyperparameters (its own prediction of 10^5 nodes takes minutes),
  checked against GPyTorch's own prediction on a few nodes.

The RBF and GPyTorch fields are meshed exactly as hapticli's (the same grid around the contacts, its
coarse-to-fine sampling, marching cubes at 0 closed at the box, components no contact touches dropped), so
differences come from the fields, not the meshing. Contacts are sampled uniformly by area with the exact face
normals; "100 noisy" adds 1 mm (std per axis) to the positions and turns each normal by an angle of std 5 deg
about a random perpendicular axis. Shapes: the accuracy table's seven (tests/support/shapes.py) and four
procedural ones that no test uses, all at 0.15 m. Scores (Occupancy Networks, 100k samples per surface):
Chamfer-L1 in % of the longest side, normal consistency, F-score at 1 % of the side, watertightness; time is
each method's wall time over hapticli's on the same contacts in the same run (median over shapes).

Needs the peers extra (`pip install .[peers]`; `make peers` does it). Usage:

    nice python benchmarks/peers.py [--conditions 15 50 100 100n 1000 10000] [--shapes ...] [--methods ...]
        [--json results.json] [--from-json results.json] [--floor]

Prints the Markdown tables on stdout, progress on stderr.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
import warnings
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import trimesh

from hapticli.errors import HapticliError
from hapticli.evaluation.metrics import Directed, fscore, surface_metrics
from hapticli.evaluation.sampling import SurfaceSamples, sample_surface
from hapticli.meshing.surface import mesh_field
from hapticli.reconstruction import ReconstructOptions, reconstruct

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # the fixtures in tests/support
from support.shapes import LONGEST_SIDE, SHAPE_NAMES, load_shape

CONDITIONS = ("15", "50", "100", "100n", "1000", "10000")
NOISE_POSITION, NOISE_ANGLE = 1e-3, np.radians(5.0)  # the "100 noisy" condition: 1 mm, 5 deg
RBF_EPS = 0.01  # off-surface offset, fraction of the bounding box's longest side
# largest contact sets a peer runs on (--limit METHOD N): the RBF's dense solve has 3N unknowns (N = 10^4: 7 GB
# and an hour), GPyTorch's 300 Adam steps of exact inference on 4N take about 30 minutes per shape at N = 1000
LIMITS = {"rbf": 1000, "gpytorch": 100}
GPYTORCH_ITERATIONS, GPYTORCH_LR = 300, 0.1
FSCORE_TAU = 0.01  # fraction of the longest side


def procedural_shapes() -> dict[str, trimesh.Trimesh]:
    """Shapes that no test or tuning used: a cylinder (rims), a capsule, an ellipsoid, an L bracket."""
    ellipsoid = trimesh.creation.icosphere(subdivisions=5)
    ellipsoid.apply_scale((1.0, 0.6, 0.4))
    plate = trimesh.creation.box(extents=(1.0, 0.6, 0.15))
    plate.apply_translation((0.0, 0.0, -0.425))
    wall = trimesh.creation.box(extents=(0.15, 0.6, 1.0))
    wall.apply_translation((-0.425, 0.0, 0.0))
    bracket = trimesh.boolean.union([plate, wall], engine="manifold")
    return {
        "cylinder": trimesh.creation.cylinder(radius=0.35, height=1.0, sections=128),
        "capsule": trimesh.creation.capsule(height=0.6, radius=0.25, count=(64, 64)),
        "ellipsoid": ellipsoid,
        "bracket": bracket,
    }


@dataclass(frozen=True)
class Shape:
    name: str
    mesh: trimesh.Trimesh  # centred, longest side LONGEST_SIDE

    @property
    def side(self) -> float:
        return float(self.mesh.extents.max())


def load_shapes(names: list[str]) -> list[Shape]:
    procedural = procedural_shapes()
    shapes = []
    for name in names:
        if name in procedural:
            mesh = procedural[name]
            mesh.apply_translation(-mesh.bounds.mean(axis=0))
            mesh.apply_scale(LONGEST_SIDE / float(mesh.extents.max()))
        else:
            mesh = load_shape(name).mesh
        shapes.append(Shape(name, mesh))
    return shapes


def contacts_for(shape: Shape, condition: str) -> SurfaceSamples:
    """The contact set of a condition ('100n': 100 noisy), seeded by the shape's name and the count."""
    count = int(condition.rstrip("n"))
    seed = np.random.SeedSequence([count, *shape.name.encode()])
    exact = sample_surface(shape.mesh, count, seed)
    if not condition.endswith("n"):
        return exact
    rng = np.random.default_rng(np.random.SeedSequence([count, 1, *shape.name.encode()]))
    points = exact.points + rng.normal(0.0, NOISE_POSITION, exact.points.shape)
    n = exact.normals
    axis = np.cross(n, rng.normal(size=n.shape))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    angle = rng.normal(0.0, NOISE_ANGLE, len(n))[:, None]
    turned = n * np.cos(angle) + np.cross(axis, n) * np.sin(angle)  # Rodrigues, axis perpendicular to n
    return SurfaceSamples(points, turned / np.linalg.norm(turned, axis=1, keepdims=True))


# --- the methods: each maps contacts to a mesh (or raises) -------------------------------------------------

Method = Callable[[np.ndarray, np.ndarray, int], trimesh.Trimesh]


def run_hapticli(points: np.ndarray, normals: np.ndarray, resolution: int) -> trimesh.Trimesh:
    return reconstruct(points, normals, ReconstructOptions(resolution=resolution)).mesh


def _open3d():
    """Open3D's wheel links libusb (for its RealSense reader) which a bare machine lacks: libusb-package
    ships it, and loading it first lets the dynamic linker resolve Open3D's dependency by its soname."""
    import ctypes

    import libusb_package

    ctypes.CDLL(str(libusb_package.get_library_path()), mode=ctypes.RTLD_GLOBAL)
    import open3d

    return open3d


def poisson(depth: int) -> Method:
    def run(points: np.ndarray, normals: np.ndarray, resolution: int) -> trimesh.Trimesh:
        o3d = _open3d()

        cloud = o3d.geometry.PointCloud()
        cloud.points = o3d.utility.Vector3dVector(points)
        cloud.normals = o3d.utility.Vector3dVector(normals)
        mesh, _ = o3d.geometry.TriangleMesh.create_from_point_cloud_poisson(cloud, depth=depth)
        if not len(mesh.triangles):
            raise RuntimeError("empty mesh")
        return trimesh.Trimesh(np.asarray(mesh.vertices), np.asarray(mesh.triangles), process=True)

    return run


def carr_rbf(kernel: str) -> Method:
    def run(points: np.ndarray, normals: np.ndarray, resolution: int) -> trimesh.Trimesh:
        from scipy.interpolate import RBFInterpolator

        if len(points) > LIMITS["rbf"]:
            raise SkipError(f"dense RBF above {LIMITS['rbf']} contacts")
        eps = RBF_EPS * float(np.ptp(points, axis=0).max())
        centres = np.vstack([points, points + eps * normals, points - eps * normals])
        values = np.concatenate([np.zeros(len(points)), np.full(len(points), eps), np.full(len(points), -eps)])
        rbf = RBFInterpolator(centres, values, kernel=kernel, degree=1)
        return mesh_field(rbf, points, resolution)[0]

    return run


class SkipError(Exception):
    """The method is not run at this size (said in the table as '-')."""


def run_gpytorch(points: np.ndarray, normals: np.ndarray, resolution: int) -> trimesh.Trimesh:
    """PEERS.md's GPyTorch set-up: fit by Adam on the marginal likelihood, the grid by the closed form."""
    import gpytorch
    import torch

    from hapticli.gpis.covariance import joint, prediction_cross
    from hapticli.gpis.kernels import SquaredExponential

    if len(points) > LIMITS["gpytorch"]:
        raise SkipError(f"exact GP above {LIMITS['gpytorch']} contacts")
    centre, half = (points.min(axis=0) + points.max(axis=0)) / 2, float(np.ptp(points, axis=0).max()) / 2
    x = torch.tensor((points - centre) / half, dtype=torch.float64)
    y = torch.tensor(np.column_stack([np.zeros(len(points)), normals]), dtype=torch.float64)

    class GradGP(gpytorch.models.ExactGP):
        def __init__(self, likelihood: gpytorch.likelihoods.Likelihood) -> None:
            super().__init__(x, y, likelihood)
            self.mean_module = gpytorch.means.ConstantMeanGrad()
            self.covar_module = gpytorch.kernels.ScaleKernel(gpytorch.kernels.RBFKernelGrad())

        def forward(self, t: torch.Tensor) -> gpytorch.distributions.MultitaskMultivariateNormal:
            return gpytorch.distributions.MultitaskMultivariateNormal(self.mean_module(t), self.covar_module(t))

    likelihood = gpytorch.likelihoods.MultitaskGaussianLikelihood(num_tasks=4).double()
    model = GradGP(likelihood).double()
    model.train()
    likelihood.train()
    optimiser = torch.optim.Adam(model.parameters(), lr=GPYTORCH_LR)
    mll = gpytorch.mlls.ExactMarginalLogLikelihood(likelihood, model)
    for _ in range(GPYTORCH_ITERATIONS):
        optimiser.zero_grad()
        loss = -mll(model(x), y)
        loss.backward()
        optimiser.step()
    model.eval()
    likelihood.eval()
    scale = float(model.covar_module.outputscale)
    length = float(model.covar_module.base_kernel.lengthscale)
    constant = float(model.mean_module.constant)
    noise = likelihood.task_noises.detach().numpy() + float(likelihood.noise)
    kernel = SquaredExponential(length, np.sqrt(scale))
    xn = x.numpy()
    K = joint(kernel, xn, xn)
    K[np.diag_indices_from(K)] += np.concatenate([np.full(len(xn), noise[0]), np.tile(noise[1:], len(xn))])
    target = np.concatenate([-constant * np.ones(len(xn)), normals.ravel()])
    alpha = np.linalg.solve(K, target)

    def field(q: np.ndarray) -> np.ndarray:
        qn = (q - centre) / half
        out = np.empty(len(qn))
        for s in range(0, len(qn), 4096):
            out[s : s + 4096] = constant + prediction_cross(kernel, qn[s : s + 4096], xn, xn, "value") @ alpha
        return out

    probe = points[:5] + 0.1 * half * normals[:5]
    with torch.no_grad(), gpytorch.settings.fast_pred_var(False):
        own = model(torch.tensor((probe - centre) / half)).mean[:, 0].numpy()
    if not np.allclose(own, field(probe), atol=1e-5 * (1 + np.abs(own).max())):
        raise RuntimeError(f"closed-form mean disagrees with GPyTorch's ({field(probe)} vs {own})")
    return mesh_field(field, points, resolution)[0]


METHODS: dict[str, Method] = {
    "hapticli": run_hapticli,
    "Open3D Poisson depth 6": poisson(6),
    "Open3D Poisson depth 7": poisson(7),
    "Open3D Poisson depth 8": poisson(8),
    "Carr RBF thin-plate": carr_rbf("thin_plate_spline"),
    "Carr RBF biharmonic": carr_rbf("linear"),
    "GPyTorch RBFKernelGrad": run_gpytorch,
}


@dataclass
class Trial:
    shape: str
    condition: str
    method: str
    seconds: float
    status: str  # "ok", "skipped", or the failure
    chamfer: float = float("nan")  # % of the longest side
    accuracy: float = float("nan")  # reconstruction -> truth, %
    completeness: float = float("nan")  # truth -> reconstruction, %
    normal_consistency: float = float("nan")
    fscore: float = float("nan")
    watertight: bool = False
    volume_ratio: float = float("nan")


def score(trial: Trial, mesh: trimesh.Trimesh, shape: Shape, samples: int) -> None:
    got, truth = sample_surface(mesh, samples, 1), sample_surface(shape.mesh, samples, 2)
    acc, comp = Directed.between(got, truth), Directed.between(truth, got)
    m = surface_metrics(acc, comp)
    trial.chamfer = 100 * m.chamfer_l1 / shape.side
    trial.accuracy, trial.completeness = 100 * m.accuracy / shape.side, 100 * m.completeness / shape.side
    trial.normal_consistency = m.normal_consistency
    trial.fscore = fscore(acc, comp, FSCORE_TAU * shape.side).fscore
    trial.watertight = bool(mesh.is_watertight)
    if mesh.is_watertight:
        trial.volume_ratio = float(mesh.volume / shape.mesh.volume)


def run_trial(shape: Shape, condition: str, method: str, contacts: SurfaceSamples, args: argparse.Namespace) -> Trial:
    start = time.perf_counter()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            mesh = METHODS[method](contacts.points, contacts.normals, args.resolution)
    except SkipError as exc:
        return Trial(shape.name, condition, method, 0.0, f"skipped: {exc}")
    except (HapticliError, RuntimeError, ValueError, np.linalg.LinAlgError) as exc:
        return Trial(shape.name, condition, method, time.perf_counter() - start, f"failed: {exc}")
    trial = Trial(shape.name, condition, method, time.perf_counter() - start, "ok")
    score(trial, mesh, shape, args.samples)
    return trial


# --- tables ------------------------------------------------------------------------------------------------


def _median(values: list[float]) -> float:
    return statistics.median(values) if values else float("nan")


def summary(trials: list[Trial], conditions: list[str], methods: list[str], key: str, fmt: str) -> list[str]:
    """Median of `key` over shapes per method and condition, with the median time ratio to hapticli."""
    base = {(t.shape, t.condition): t.seconds for t in trials if t.method == "hapticli" and t.status == "ok"}
    head = " | ".join(f"{c[:-1]} noisy" if c.endswith("n") else c for c in conditions)
    lines = [f"| method | {head} |", "|---" * (len(conditions) + 1) + "|"]
    for method in methods:
        cells = []
        for c in conditions:
            group = [t for t in trials if t.method == method and t.condition == c]
            ok = [t for t in group if t.status == "ok"]
            if not group or all(t.status.startswith("skipped") for t in group):
                cells.append("–")
                continue
            failed = len(group) - len(ok)
            values = [getattr(t, key) for t in ok]
            cell = fmt.format(_median(values)) if ok else "failed"
            notes = []
            if method != "hapticli" and key == "chamfer":
                ratios = [t.seconds / base[(t.shape, c)] for t in ok if (t.shape, c) in base]
                if ratios:
                    notes.append(f"{_median(ratios):.2g}x")
            if failed:
                notes.append(f"{failed} of {len(group)} failed")
            cells.append(cell + (f" ({', '.join(notes)})" if notes else ""))
        lines.append(f"| {method} | {' | '.join(cells)} |")
    return lines


def watertight_table(trials: list[Trial], conditions: list[str], methods: list[str]) -> list[str]:
    lines = [f"| method | {' | '.join(conditions)} |", "|---" * (len(conditions) + 1) + "|"]
    for method in methods:
        cells = []
        for c in conditions:
            group = [t for t in trials if t.method == method and t.condition == c and not t.status.startswith("skip")]
            cells.append(f"{sum(t.watertight for t in group)}/{len(group)}" if group else "–")
        lines.append(f"| {method} | {' | '.join(cells)} |")
    return lines


def per_shape(trials: list[Trial], condition: str, methods: list[str], shapes: list[str]) -> list[str]:
    lines = [f"| shape | {' | '.join(methods)} |", "|---" * (len(methods) + 1) + "|"]
    for s in shapes:
        cells = []
        for m in methods:
            t = next((t for t in trials if t.shape == s and t.condition == condition and t.method == m), None)
            if t is None or t.status.startswith("skip"):
                cells.append("–")
            elif t.status != "ok":
                cells.append("failed")
            else:
                cells.append(f"{t.chamfer:.2f} ({t.accuracy:.2f}/{t.completeness:.2f})")
        lines.append(f"| {s} | {' | '.join(cells)} |")
    return lines


def best_peer_ratio(trials: list[Trial], condition: str, methods: list[str]) -> str:
    """hapticli's median Chamfer over the best peer's (the peer with the lowest median)."""
    med = {}
    for m in methods:
        ok = [t.chamfer for t in trials if t.method == m and t.condition == condition and t.status == "ok"]
        if ok:
            med[m] = _median(ok)
    peers = {m: v for m, v in med.items() if not m.startswith("hapticli")}
    if "hapticli" not in med or not peers:
        return "–"
    best = min(peers, key=peers.get)
    return f"{med['hapticli'] / peers[best]:.2f} ({best})"


def report(trials: list[Trial], conditions: list[str], methods: list[str], shapes: list[str]) -> str:
    out = [
        f"Median over {len(shapes)} shapes ({', '.join(shapes)}), {LONGEST_SIDE:g} m longest side.",
        "",
        "Chamfer-L1, % of the longest side (time as a multiple of hapticli's on the same contacts):",
        "",
        *summary(trials, conditions, methods, "chamfer", "{:.2f}"),
        "",
        "hapticli's median Chamfer-L1 over the best peer's: "
        + ", ".join(f"{c}: {best_peer_ratio(trials, c, methods)}" for c in conditions),
        "",
        "Normal consistency:",
        "",
        *summary(trials, conditions, methods, "normal_consistency", "{:.3f}"),
        "",
        f"F-score at {100 * FSCORE_TAU:g} % of the side:",
        "",
        *summary(trials, conditions, methods, "fscore", "{:.3f}"),
        "",
        "Watertight outputs:",
        "",
        *watertight_table(trials, conditions, methods),
        "",
        "hapticli's median wall time [s]: "
        + ", ".join(
            f"{c}: {_median([t.seconds for t in trials if t.method == 'hapticli' and t.condition == c]):.2f}"
            for c in conditions
        ),
    ]
    for c in conditions:
        out += ["", f"Per shape, {c} contacts: Chamfer-L1 % (reconstruction->truth / truth->reconstruction):", ""]
        out += per_shape(trials, c, methods, shapes)
    failures = [t for t in trials if t.status.startswith("failed")]
    if failures:
        out += ["", "Failures:"] + [f"- {t.method}, {t.shape}, {t.condition}: {t.status}" for t in failures]
    return "\n".join(out)


def sampling_floor(shapes: list[Shape], samples: int) -> str:
    """Each true mesh scored against itself (two independent sample sets): the Chamfer-L1 that an exact
    reconstruction gets, below which no method's score can go."""
    rows = ["| shape | Chamfer-L1 % of the true mesh |", "|---|---|"]
    floors = []
    for shape in shapes:
        trial = Trial(shape.name, "truth", "truth", 0.0, "ok")
        score(trial, shape.mesh, shape, samples)
        floors.append(trial.chamfer)
        rows.append(f"| {shape.name} | {trial.chamfer:.3f} |")
    return "\n".join([*rows, "", f"median: {_median(floors):.3f} % ({samples} samples per surface)"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    all_shapes = [*SHAPE_NAMES, *procedural_shapes()]
    parser.add_argument("--conditions", nargs="+", choices=CONDITIONS, default=list(CONDITIONS))
    parser.add_argument("--shapes", nargs="+", choices=all_shapes, default=all_shapes, metavar="SHAPE")
    parser.add_argument("--methods", nargs="+", choices=list(METHODS), default=list(METHODS), metavar="METHOD")
    parser.add_argument("--resolution", type=int, default=ReconstructOptions.resolution)
    parser.add_argument("--samples", type=int, default=100_000, help="surface samples per score (default 100k)")
    parser.add_argument(
        "--limit", nargs=2, action="append", default=[], metavar=("PEER", "N"), help="rbf or gpytorch: largest N"
    )
    parser.add_argument("--json", type=Path, help="also write every trial to this file")
    parser.add_argument("--from-json", type=Path, help="print the tables of an earlier run instead of running")
    parser.add_argument("--floor", action="store_true", help="print the scores' sampling floor per shape and stop")
    parser.add_argument(
        "--reuse",
        type=Path,
        help="take the trials of methods not run now from this earlier --json (e.g. rerun hapticli after a change)",
    )
    args = parser.parse_args()
    for peer, n in args.limit:
        if peer not in LIMITS:
            parser.error(f"--limit: unknown peer {peer!r} (choose {', '.join(LIMITS)})")
        LIMITS[peer] = int(n)
    if "hapticli" not in args.methods:
        args.methods.insert(0, "hapticli")
    if args.floor:
        print(sampling_floor(load_shapes(args.shapes), args.samples))
        return
    if args.from_json:
        trials = [Trial(**t) for t in json.loads(args.from_json.read_text())]
        shapes = list(dict.fromkeys(t.shape for t in trials))
        conditions = [c for c in CONDITIONS if any(t.condition == c for t in trials)]
        methods = [m for m in METHODS if any(t.method == m for t in trials)]
        print(report(trials, conditions, methods, shapes))
        return
    trials = []
    for shape in load_shapes(args.shapes):
        for condition in args.conditions:
            contacts = contacts_for(shape, condition)
            for method in args.methods:
                print(f"{shape.name}, {condition} contacts, {method} ...", file=sys.stderr, flush=True)
                trial = run_trial(shape, condition, method, contacts, args)
                trials.append(trial)
                if trial.status != "ok":
                    print(f"  {trial.status}", file=sys.stderr, flush=True)
        if args.json:
            args.json.write_text(json.dumps([asdict(t) for t in trials]))
    methods = args.methods
    if args.reuse:
        done = {(t.shape, t.condition, t.method) for t in trials}
        earlier = [Trial(**t) for t in json.loads(args.reuse.read_text())]
        trials += [t for t in earlier if (t.shape, t.condition, t.method) not in done and t.shape in args.shapes]
        methods = [m for m in METHODS if any(t.method == m for t in trials)]
        if args.json:
            args.json.write_text(json.dumps([asdict(t) for t in trials]))
    print(report(trials, args.conditions, methods, args.shapes))


if __name__ == "__main__":
    main()
