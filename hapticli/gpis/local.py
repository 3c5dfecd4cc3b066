"""Local GP experts blended by a partition of unity: GPIS for thousands of contacts.

A dense GPIS with normals solves a 4N x 4N system (N = 20000: 51 GB, hours). Surfaces are local: a
k-d tree splits the contacts into leaves of at most `leaf_size`; each leaf's box, grown by `overlap`,
is the support of one expert, a dense GPIS fitted to the contacts inside it. The experts share one
frame and prior mean, and are blended with smooth (C2) bump weights that vanish on their box borders:
f = sum w_i f_i / sum w_i; where no expert's box reaches, a coarse global expert fitted to a
subsample decides (inside large objects, far outside the data). Cost: N / leaf_size
solves of a few thousand unknowns, and each query point sees only the few experts around it. The experts
are fitted and evaluated in one contiguous run per core, in forked processes (forked.py).
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from threadpoolctl import ThreadpoolController

from hapticli.errors import InputError
from hapticli.forked import CORES, forked_map
from hapticli.gpis.model import Frame, GPISModel, Hyper, fit_in_frame, loo_value_residuals, model_frame

LEAF_SIZE = 50
LEAF_SPREAD = 2.0  # a leaf wider than this x the median leaf's longest side is split again
OVERLAP = 0.2  # each side of a leaf box grows by this fraction of the median leaf's longest side
BACKGROUND_SIZE = 300
BACKGROUND_WEIGHT = 1.0  # only used where no expert covers, so its size does not matter
CHUNK_ROWS = 2048
PARALLEL_PAIRS = 1e6  # (query point, contact) pairs from which an evaluation is split over the cores (~10 ms)
MAX_BUCKETS = 256  # along each axis, for in_boxes (a tiny median box must not make billions)


def expert_boxes(points: np.ndarray, leaves: list[np.ndarray], overlap: float) -> tuple[np.ndarray, np.ndarray]:
    """Centres and half sizes (k, D) of the experts' supports: each leaf's bounding box grown on each side
    by `overlap` x the median leaf's longest side. Not by the leaf's own: k-d cells are disjoint, so a
    leaf's box holds only its contacts, but a leaf in a sparse region (stray faces of a scanned mesh) is
    large, and growing it by its own size reached into the dense surface around it (on the cracker box at
    10^4 contacts, an expert of 1467 contacts where the median holds 210); a tiny leaf (a few contacts
    cut off at a face's edge) still reaches its neighbours."""
    lo = np.array([points[i].min(axis=0) for i in leaves])
    hi = np.array([points[i].max(axis=0) for i in leaves])
    grow = overlap * float(np.median((hi - lo).max(axis=1))) + 1e-9
    return (lo + hi) / 2, (hi - lo) / 2 + grow


def in_box(points: np.ndarray, centre: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Indices of the (N, D) points inside the box."""
    within = np.abs(points - centre) <= half
    inside = within[:, 0].copy()
    for axis in range(1, within.shape[1]):  # column by column: all(axis=1) over 3 columns took twice as long
        inside &= within[:, axis]
    return np.flatnonzero(inside)


def in_boxes(points: np.ndarray, centres: np.ndarray, halves: np.ndarray) -> list[np.ndarray]:
    """Indices (sorted) of the (N, D) points inside each of the (k, D) boxes. The points are bucketed once
    on a grid of half the median box's size, so each box tests only the points of the few buckets it
    overlaps: testing every point was 3/4 of the local experts' evaluation at 10^4 contacts, and the slab
    a box spans along one axis still held ~15x its points (a third of the evaluation's CPU time). Buckets
    as large as the median box took a fifth longer, a third or a quarter of its size as long as half."""
    if not len(points) or not len(centres):
        return [np.empty(0, int) for _ in centres]
    lo, extent = points.min(axis=0), np.ptp(points, axis=0)
    cell = np.maximum(np.median(halves, axis=0), extent / MAX_BUCKETS) + 1e-12
    dims = (extent // cell).astype(int) + 1
    key = np.ravel_multi_index(tuple(((points - lo) // cell).astype(int).T), dims)
    order = np.argsort(key, kind="stable")
    key = key[order]
    # a hair wider than the box: |p - c| <= h and (p - lo) // cell round differently at a border
    slack = 1e-9 * (float(extent.max()) + float(np.abs(points).max()))
    first = np.clip((centres - halves - slack - lo) // cell, 0, dims - 1).astype(int)
    last = np.clip((centres + halves + slack - lo) // cell, 0, dims - 1).astype(int)
    inside = []
    for c, h, a, b in zip(centres, halves, first, last, strict=True):
        # the box's buckets: every combination along the leading axes, a contiguous run of keys along the last
        lead = np.meshgrid(*[np.arange(a[i], b[i] + 1) for i in range(len(dims) - 1)], indexing="ij")
        lead = [axis.ravel() for axis in lead]
        start = np.searchsorted(key, np.ravel_multi_index((*lead, np.full(len(lead[0]), a[-1])), dims), "left")
        stop = np.searchsorted(key, np.ravel_multi_index((*lead, np.full(len(lead[0]), b[-1])), dims), "right")
        near = np.sort(np.concatenate([order[i:j] for i, j in zip(start, stop, strict=True)]))
        inside.append(near[in_box(points[near], c, h)])
    return inside


def split_leaves(points: np.ndarray, leaf_size: int) -> list[np.ndarray]:
    """Index sets of a k-d tree's leaves: median splits along the longest extent, until a leaf holds at
    most `leaf_size` points and is at most LEAF_SPREAD x the median leaf's longest side. A count alone left
    leaves that hold strips of two surfaces facing each other (the cracker box's front and back, 4 cm apart):
    their grown boxes took in both surfaces, and four experts held 440-586 contacts where the median one
    holds 84, 4x the cost of the whole fit and of the outlier test."""
    leaves = _split(points, [np.arange(len(points))], lambda idx, side: len(idx) > leaf_size)
    limit = LEAF_SPREAD * float(np.median([np.ptp(points[i], axis=0).max() for i in leaves]))
    return _split(points, leaves, lambda idx, side: side > limit and len(idx) > 1)


def _split(
    points: np.ndarray, stack: list[np.ndarray], too_big: Callable[[np.ndarray, float], bool]
) -> list[np.ndarray]:
    """Median-split the index sets until none is too_big(indices, longest side)."""
    stack, leaves = list(stack), []
    while stack:
        idx = stack.pop()
        p = points[idx]
        extent = np.ptp(p, axis=0)
        if not too_big(idx, float(extent.max())):
            leaves.append(idx)
            continue
        axis = int(np.argmax(extent))
        order = np.argsort(p[:, axis], kind="stable")
        cut = _median_cut(p[order, axis])
        stack += [idx[order[:cut]], idx[order[cut:]]]
    return leaves


def _median_cut(values: np.ndarray) -> int:
    """Where to split sorted values near their middle without separating equal ones: contacts on an
    axis-aligned face share a coordinate, and cutting among them gives two leaves that interleave over
    the whole face (on an L bracket at 10^4 contacts, one expert then held all of them: a 200 s fit)."""
    half = len(values) // 2
    left = int(np.searchsorted(values, values[half], "left"))
    right = int(np.searchsorted(values, values[half], "right"))
    if left == 0 and right == len(values):  # all equal (coincident points): any cut will do
        return half
    if left == 0 or (right < len(values) and right - half < half - left):
        return right
    return left


@functools.cache
def _native_pools() -> ThreadpoolController:
    """The thread pools of the process's native libraries (BLAS, OpenMP), found once: each
    threadpool_limits() scans every loaded library again (7 ms with scipy and trimesh loaded, six times in
    a reconstruction of local experts)."""
    return ThreadpoolController()


def _smootherstep(t: np.ndarray) -> np.ndarray:
    t = np.clip(t, 0.0, 1.0)
    return t * t * t * (t * (6.0 * t - 15.0) + 10.0)


def _smootherstep_slope(t: np.ndarray) -> np.ndarray:
    t = np.clip(t, 0.0, 1.0)
    return 30.0 * t * t * (t - 1.0) ** 2


@dataclass
class LocalGPIS:
    """Partition-of-unity blend of local experts; called like GPISModel (values, gradients, variance)."""

    experts: list[GPISModel]
    centres: np.ndarray  # (k, D) blending box centres, normalised coordinates
    halves: np.ndarray  # (k, D) blending box half sizes
    background: GPISModel
    frame: Frame
    leaves: list[np.ndarray]  # contact indices of each expert's leaf
    members: list[np.ndarray]  # contact indices each expert was fitted to (its box: around, then the leaf)
    residuals: np.ndarray | None = None  # (N,) leave-one-out residuals (fit_local(residuals=True))

    @property
    def dim(self) -> int:
        return self.centres.shape[1]

    @property
    def variance(self) -> bool:
        """Whether the experts kept their factors, which the variance needs (fit_local(variance=True))."""
        return all(e.factor.size for e in self.experts)

    def _weights(self, i: int, x: np.ndarray, grad: bool) -> tuple[np.ndarray, np.ndarray | None]:
        u = np.abs(x - self.centres[i]) / self.halves[i]
        s = _smootherstep(1.0 - u)
        w = s.prod(axis=1)
        if not grad:
            return w, None
        ds = -_smootherstep_slope(1.0 - u) * np.sign(x - self.centres[i]) / self.halves[i]
        dw = np.column_stack([ds[:, a] * np.prod(np.delete(s, a, axis=1), axis=1) for a in range(self.dim)])
        return w, dw

    def __call__(self, x: np.ndarray, grad: bool = False, var: bool = False) -> np.ndarray | tuple[np.ndarray, ...]:
        x = np.atleast_2d(np.asarray(x, dtype=float))
        if x.shape[1] != self.dim:
            raise InputError(f"query points have {x.shape[1]} coordinates, the model {self.dim}")
        if var and not self.variance:
            raise InputError("these local experts were fitted without their variance (fit_local(variance=True))")
        xn = self.frame.to_model(x)
        covered = in_boxes(xn, self.centres, self.halves)  # on a box's border the weight is 0: in or out, the same

        # far from every expert the coarse global expert decides: it is the last of the models blended
        inside = np.zeros(len(xn), bool)
        for rows in covered:
            inside[rows] = True
        models, covered = [*self.experts, self.background], [*covered, np.flatnonzero(~inside)]

        def blend(run: np.ndarray) -> np.ndarray:
            """Sums over the models of one run, (m, columns): w, w f, then w var f, then grad w, grad (w f)."""
            sums = np.zeros((len(xn), 2 + var + 2 * self.dim * grad))
            for i in run:
                rows = covered[i]
                if i == len(self.experts):
                    w, dw = np.full(len(rows), BACKGROUND_WEIGHT), np.zeros((len(rows), self.dim)) if grad else None
                else:
                    w, dw = self._weights(i, xn[rows], grad)
                if len(rows):
                    self._add(sums, models[i], xn, rows, w, dw, var)
            return sums

        with _native_pools().limit(limits=1):  # one BLAS thread per process
            cost = np.array([len(rows) * len(e.Xv) for rows, e in zip(covered, models, strict=True)], float)
            sums = sum(forked_map(blend, _runs(cost, PARALLEL_PAIRS)))
        W, F = sums[:, 0], sums[:, 1]
        value = F / W
        out = [self.frame.value_scale * value]
        if grad:
            dW, dF = sums[:, 2 + var : 2 + var + self.dim], sums[:, 2 + var + self.dim :]
            out.append((self.frame.value_scale / self.frame.scale) * (dF - value[:, None] * dW) / W[:, None])
        if var:
            out.append(self.frame.value_scale**2 * sums[:, 2] / W)
        return out[0] if len(out) == 1 else tuple(out)

    @staticmethod
    def _add(
        sums: np.ndarray,
        model: GPISModel,
        xn: np.ndarray,
        rows: np.ndarray,
        w: np.ndarray,
        dw: np.ndarray | None,
        var: bool,
    ) -> None:
        """Accumulate one model's weighted prediction at `rows` of xn into `sums` (blend's columns)."""
        D, g0 = xn.shape[1], 2 + var
        for s in range(0, len(rows), CHUNK_ROWS):
            r, ws = rows[s : s + CHUNK_ROWS], w[s : s + CHUNK_ROWS]
            f, g, v = model.predict_normalised(xn[r], dw is not None, var, threads=False)
            sums[r, 0] += ws
            sums[r, 1] += ws * f
            if var:
                sums[r, 2] += ws * v
            if dw is not None:
                dws = dw[s : s + CHUNK_ROWS]
                sums[r, g0 : g0 + D] += dws
                sums[r, g0 + D :] += ws[:, None] * g + f[:, None] * dws


def _runs(cost: np.ndarray, parallel_from: float = 0.0) -> list[np.ndarray]:
    """Indices 0..k-1 split into one contiguous run per core, of about equal total cost (k,), or one run
    if the total is below `parallel_from` (a fork costs a few milliseconds)."""
    total = np.cumsum(cost)
    if not len(cost) or total[-1] < parallel_from:
        return [np.arange(len(cost))]
    cuts = np.searchsorted(total, total[-1] * np.arange(1, CORES) / CORES)
    return [run for run in np.split(np.arange(len(cost)), cuts) if len(run)]


def fit_local(
    points: np.ndarray,
    normals: np.ndarray,
    hyper: Hyper,
    leaf_size: int = LEAF_SIZE,
    overlap: float = OVERLAP,
    seed: int = 0,
    residuals: bool = False,
    variance: bool = True,
) -> LocalGPIS:
    """Fit local experts to oriented contacts (the method for large N; normals are required).

    residuals: also each contact's leave-one-out residual (input units), from the expert of its leaf (the
    leaves partition the contacts): how far the other contacts of that expert's box put the surface from it.
    Each expert's is computed right after its fit, while its factor is in the cache. variance=False releases
    each factor after that (the mean needs none): at 10^4 contacts 256 factors of 0.8 MB, all held, were
    first touched page by page (50,000 page faults, 0.1 s of system time), where a released one's memory is
    reused by the next expert."""
    if normals is None:
        raise InputError("the local method needs normals (the positions-only baseline is a global fit)")
    hyper.check()
    frame, prior = model_frame(points, True, hyper)
    xn = frame.to_model(points)
    leaves = split_leaves(xn, leaf_size)
    centres, halves = expert_boxes(xn, leaves, overlap)

    # the leaf's contacts last: the outlier test's columns of L^-1 are zero above their rows
    boxed = in_boxes(xn, centres, halves)
    members = [np.concatenate([np.setdiff1d(m, leaf), leaf]) for m, leaf in zip(boxed, leaves, strict=True)]

    def fit_experts(run: np.ndarray) -> list[tuple[GPISModel, np.ndarray | None]]:
        """The experts of one run, each with its leaf's leave-one-out residuals (if asked for)."""
        fitted = []
        for k in run:
            model = fit_in_frame(points[members[k]], normals[members[k]], frame, hyper, prior)
            own = np.arange(len(members[k]) - len(leaves[k]), len(members[k]))
            loo = loo_value_residuals(model, own) if residuals else None
            fitted.append((model if variance else dataclasses.replace(model, factor=np.empty((0, 0))), loo))
        return fitted

    rng = np.random.default_rng(seed)
    sub = rng.choice(len(points), size=min(BACKGROUND_SIZE, len(points)), replace=False)
    # one BLAS thread in each process, and for the background's small solve: right after a pool of threads,
    # OpenBLAS's own threads took 0.2-0.6 s for what one thread does in 0.04 s
    with _native_pools().limit(limits=1):
        runs = _runs(np.array([len(m) ** 3 for m in members], dtype=float))
        fitted = [pair for part in forked_map(fit_experts, runs) for pair in part]  # the runs are in order
        background = fit_in_frame(points[sub], normals[sub], frame, hyper, prior)
    loo = np.zeros(len(points)) if residuals else None
    if loo is not None:
        for leaf, (_, r) in zip(leaves, fitted, strict=True):
            loo[leaf] = r
    experts = [model for model, _ in fitted]
    return LocalGPIS(experts, centres, halves, background, frame, leaves, members, loo)
