"""Regular grids over a box, and coarse-to-fine sampling of an implicit function near its zero level.

A dense grid costs O(res^D) evaluations; the surface only crosses O(res^(D-1)) cells. Starting from a
coarse grid, only cells that may hold the zero level (a sign change, or |f| small compared with the
spread of f over the cell) are refined; elsewhere values are interpolated, which keeps their sign. The
result is a full array that marching cubes/squares can use, at a cost that grows with the surface.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

Field = Callable[[np.ndarray], np.ndarray]
Progress = Callable[[int, int], None]

COARSEST_CELLS = 16  # cells along the longest side of the first level
NEAR_FACTOR = 0.5  # a cell is refined when min|f| <= NEAR_FACTOR x (max f - min f) over its corners


@dataclass(frozen=True)
class Grid:
    """Nodes lo + h * index, index in [0, shape): h is the cell size, the same along every axis."""

    lo: np.ndarray
    h: float
    shape: tuple[int, ...]

    @classmethod
    def around(cls, lo: np.ndarray, hi: np.ndarray, resolution: int) -> Grid:
        """A grid covering [lo, hi] with `resolution` cells along the longest side."""
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        h = float((hi - lo).max()) / resolution
        shape = tuple(math.ceil(e / h - 1e-9) + 1 for e in hi - lo)
        return cls(lo, h, shape)

    @property
    def dim(self) -> int:
        return len(self.shape)

    def nodes(self, index: np.ndarray) -> np.ndarray:
        """Coordinates of integer node indices (m, D)."""
        return self.lo + self.h * index


def _coarse_step(shape: tuple[int, ...]) -> int:
    """A power of two such that the coarsest level has about COARSEST_CELLS cells along the longest side."""
    return 1 << max(0, math.floor(math.log2(max(max(shape) - 1, 1) / COARSEST_CELLS)))


def _upsample(values: np.ndarray) -> np.ndarray:
    """Multilinear interpolation onto a grid of half the spacing (n -> 2n - 1 nodes per axis)."""
    for axis in range(values.ndim):
        n = values.shape[axis]
        shape = list(values.shape)
        shape[axis] = 2 * n - 1
        out = np.empty(shape)
        even = [slice(None)] * values.ndim
        odd = [slice(None)] * values.ndim
        even[axis], odd[axis] = slice(0, None, 2), slice(1, None, 2)
        lo = [slice(None)] * values.ndim
        hi = [slice(None)] * values.ndim
        lo[axis], hi[axis] = slice(0, -1), slice(1, None)
        out[tuple(even)] = values
        out[tuple(odd)] = 0.5 * (values[tuple(lo)] + values[tuple(hi)])
        values = out
    return values


def _cell_extremes(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Minimum and maximum of every cell's 2^D corners, separably: one pairwise pass per axis."""
    lo = hi = values
    for axis in range(values.ndim):
        a = [slice(None)] * values.ndim
        b = [slice(None)] * values.ndim
        a[axis], b[axis] = slice(0, -1), slice(1, None)
        lo = np.minimum(lo[tuple(a)], lo[tuple(b)])
        hi = np.maximum(hi[tuple(a)], hi[tuple(b)])
    return lo, hi


def _active_cells(values: np.ndarray) -> np.ndarray:
    """Cells that may contain the zero level: a sign change, or |f| small against f's spread over them."""
    lo, hi = _cell_extremes(values)
    near = np.minimum(np.abs(lo), np.abs(hi)) <= NEAR_FACTOR * (hi - lo)
    return (lo <= 0) & (hi >= 0) | near


def _nodes_of_cells(cells: np.ndarray) -> np.ndarray:
    """At half the spacing: the nodes inside or on the border of the marked coarse cells."""
    mask = np.zeros(tuple(2 * c + 1 for c in cells.shape), dtype=bool)
    for offset in itertools.product((0, 1, 2), repeat=cells.ndim):
        mask[tuple(slice(o, o + 2 * c, 2) for o, c in zip(offset, cells.shape, strict=True))] |= cells
    return mask


def sample_near_surface(field: Field, grid: Grid, progress: Progress | None = None) -> tuple[np.ndarray, int]:
    """Values of `field` on every node of `grid`: exact near the zero level, interpolated elsewhere.

    Returns the array (grid.shape) and how many nodes were evaluated exactly.
    """
    step = _coarse_step(grid.shape)
    # the level hierarchy needs (multiple of step) + 1 nodes per axis; extra nodes are cut off at the end
    padded = tuple(((n - 1 + step - 1) // step) * step + 1 for n in grid.shape)
    coarse_index = np.stack(np.meshgrid(*[np.arange(0, n, step) for n in padded], indexing="ij"), -1)
    values = field(grid.nodes(coarse_index.reshape(-1, grid.dim))).reshape(coarse_index.shape[:-1])
    exact = np.ones(values.shape, dtype=bool)
    evaluated = values.size
    levels = int(math.log2(step))
    for level in range(levels):
        step //= 2
        cells = _active_cells(values)
        values = _upsample(values)
        exact = _upsample_mask(exact)
        todo = _nodes_of_cells(cells) & ~exact
        index = np.argwhere(todo)
        if len(index):
            values[todo] = field(grid.nodes(index * step))
        exact |= todo
        evaluated += len(index)
        if progress:
            progress(level + 1, levels)
    return values[tuple(slice(0, n) for n in grid.shape)], evaluated


def _upsample_mask(mask: np.ndarray) -> np.ndarray:
    """Exact nodes stay exact at half the spacing; the new in-between nodes are not."""
    out = np.zeros(tuple(2 * n - 1 for n in mask.shape), dtype=bool)
    out[tuple(slice(0, None, 2) for _ in mask.shape)] = mask
    return out


def sample_dense(field: Field, grid: Grid) -> np.ndarray:
    """Every node evaluated exactly: the reference that sample_near_surface is measured against."""
    index = np.stack(np.meshgrid(*[np.arange(n) for n in grid.shape], indexing="ij"), -1)
    return field(grid.nodes(index.reshape(-1, grid.dim))).reshape(grid.shape)
