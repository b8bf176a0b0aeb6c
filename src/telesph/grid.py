"""Bucket (uniform grid) neighbour search (paper 3.1.3, steps 1 and 2).

Step 1 assigns every particle to a cubic cell of side >= h and counting-sorts
the particles by cell; step 2 lists, for each particle, every other particle
closer than h (r <= h) from its own and the 3^d adjacent cells, as a CSR list
(``start`` of length n + 1, ``index`` int32).

Particles outside the grid box are clamped into its border cells. Clamping is
1-Lipschitz per axis, so two particles within h of each other still land in
the same or adjacent cells: the search stays exact, it only gets slower if
many particles leave the box. Non-finite positions go to cell 0 (the run's
divergence check reports them).
"""

from __future__ import annotations

import numpy as np
from numba import prange

from .parallel import parallel_kernel, serial_kernel


@parallel_kernel
def cell_ids(x, n, lo, inv_cs, dims, cell):
    """Write the linear cell id of each of the first n particles into ``cell``."""
    nx, ny, nz = dims[0], dims[1], dims[2]
    for i in prange(n):
        c = 0
        stride = 1
        for ax in range(3):
            na = dims[ax]
            t = (x[i, ax] - lo[ax]) * inv_cs
            k = 0
            if t >= 0.0:  # also false for NaN
                k = int(t) if t < na else na - 1
            c += k * stride
            stride *= na
        cell[i] = c
    return nx * ny * nz


@serial_kernel
def counting_sort(cell, n, ncells, start, order):
    """Stable counting sort by cell: ``order`` lists particles cell by cell.

    ``start`` (ncells + 1) receives each cell's first slot in ``order``.
    """
    start[:] = 0
    for i in range(n):
        start[cell[i] + 1] += 1
    for c in range(ncells):
        start[c + 1] += start[c]
    fill = start[:ncells].copy()
    for i in range(n):
        c = cell[i]
        order[fill[c]] = i
        fill[c] += 1


@parallel_kernel
def _count_neighbours(x, n, cell, dims, start, order, h2, counts):
    nx, ny, nz = dims[0], dims[1], dims[2]
    for i in prange(n):
        c = cell[i]
        ix = c % nx
        iy = (c // nx) % ny
        iz = c // (nx * ny)
        cnt = 0
        for dz in range(-1, 2):
            jz = iz + dz
            if jz < 0 or jz >= nz:
                continue
            for dy in range(-1, 2):
                jy = iy + dy
                if jy < 0 or jy >= ny:
                    continue
                for dx in range(-1, 2):
                    jx = ix + dx
                    if jx < 0 or jx >= nx:
                        continue
                    cc = (jz * ny + jy) * nx + jx
                    for s in range(start[cc], start[cc + 1]):
                        j = order[s]
                        if j == i:
                            continue
                        rx = x[i, 0] - x[j, 0]
                        ry = x[i, 1] - x[j, 1]
                        rz = x[i, 2] - x[j, 2]
                        if rx * rx + ry * ry + rz * rz <= h2:
                            cnt += 1
        counts[i] = cnt


@parallel_kernel
def _fill_neighbours(x, n, cell, dims, start, order, h2, nb_start, nb_index):
    nx, ny, nz = dims[0], dims[1], dims[2]
    for i in prange(n):
        c = cell[i]
        ix = c % nx
        iy = (c // nx) % ny
        iz = c // (nx * ny)
        k = nb_start[i]
        for dz in range(-1, 2):
            jz = iz + dz
            if jz < 0 or jz >= nz:
                continue
            for dy in range(-1, 2):
                jy = iy + dy
                if jy < 0 or jy >= ny:
                    continue
                for dx in range(-1, 2):
                    jx = ix + dx
                    if jx < 0 or jx >= nx:
                        continue
                    cc = (jz * ny + jy) * nx + jx
                    for s in range(start[cc], start[cc + 1]):
                        j = order[s]
                        if j == i:
                            continue
                        rx = x[i, 0] - x[j, 0]
                        ry = x[i, 1] - x[j, 1]
                        rz = x[i, 2] - x[j, 2]
                        if rx * rx + ry * ry + rz * rz <= h2:
                            nb_index[k] = j
                            k += 1


@serial_kernel
def _prefix(counts, n, nb_start):
    nb_start[0] = 0
    for i in range(n):
        nb_start[i + 1] = nb_start[i] + counts[i]
    return nb_start[n]


class BucketGrid:
    """Uniform grid of cells of side ``cell_size`` >= h over an axis-aligned box.

    The box is fixed (the domain) or, with ``lo``/``hi`` None, refitted to the
    particles' bounding box at every :meth:`assign`. ``max_cells`` caps the
    cell count; particles beyond a capped box are clamped (still exact).
    Work arrays are kept between steps and grown, never shrunk.
    """

    def __init__(self, dim: int, h: float, lo=None, hi=None, cell_size: float | None = None,
                 max_cells: int = 1 << 26):
        self.dim = dim
        self.h = float(h)
        self.cs = float(cell_size if cell_size is not None else h)
        if self.cs < self.h:
            raise ValueError(f"cell size {self.cs} must be >= the support radius {self.h}")
        self.fixed = lo is not None
        self.lo = np.zeros(3)
        self.dims = np.ones(3, dtype=np.int64)
        self.max_cells = int(max_cells)
        if self.fixed:
            self._fit(np.asarray(lo, float), np.asarray(hi, float))
        self.cell = np.zeros(0, dtype=np.int64)
        self.order = np.zeros(0, dtype=np.int64)
        self.start = np.zeros(1, dtype=np.int64)
        self.counts = np.zeros(0, dtype=np.int64)
        self.nb_start = np.zeros(1, dtype=np.int64)
        self.nb_index = np.zeros(0, dtype=np.int32)
        self.n = 0

    def _fit(self, lo: np.ndarray, hi: np.ndarray) -> None:
        self.lo[:] = 0.0
        self.dims[:] = 1
        span = np.maximum(hi[: self.dim] - lo[: self.dim], 0.0)
        dims = np.maximum(np.floor(span / self.cs).astype(np.int64) + 1, 1)
        while np.prod(dims) > self.max_cells:
            dims = np.maximum(dims // 2, 1)
        self.lo[: self.dim] = lo[: self.dim]
        self.dims[: self.dim] = dims

    def _ensure(self, n: int) -> None:
        if self.cell.size < n:
            cap = max(n, 2 * self.cell.size)
            self.cell = np.zeros(cap, dtype=np.int64)
            self.order = np.zeros(cap, dtype=np.int64)
            self.counts = np.zeros(cap, dtype=np.int64)
            self.nb_start = np.zeros(cap + 1, dtype=np.int64)
        ncells = int(np.prod(self.dims))
        if self.start.size < ncells + 1:
            self.start = np.zeros(ncells + 1, dtype=np.int64)

    @property
    def ncells(self) -> int:
        """Number of cells of the current box."""
        return int(np.prod(self.dims))

    def assign(self, x: np.ndarray, n: int) -> np.ndarray:
        """Step 1: bucket the first n rows of ``x`` (capacity, 3). Returns ``order``.

        ``order[:n]`` lists particle indices cell by cell; apply it with
        ``Particles.permute`` to sort memory, then call :meth:`assign` again.
        """
        if not self.fixed and n > 0:
            live = x[:n, : self.dim]
            finite = np.isfinite(live).all(axis=1)
            if finite.any():
                self._fit(live[finite].min(axis=0), live[finite].max(axis=0))
        self._ensure(n)
        ncells = self.ncells
        cell_ids(x, n, self.lo, 1.0 / self.cs, self.dims, self.cell)
        counting_sort(self.cell, n, ncells, self.start, self.order)
        self.n = n
        return self.order[:n]

    def mark_sorted(self) -> None:
        """Record that the particles were permuted by ``order``: cells follow, order = identity."""
        n = self.n
        self.cell[:n] = self.cell[:n][self.order[:n]]
        self.order[:n] = np.arange(n)

    def neighbours(self, x: np.ndarray, h: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Step 2: CSR neighbour lists of the bucketed particles, for r <= h.

        Returns ``(start, index)``: particle i's neighbours are
        ``index[start[i]:start[i+1]]`` (self excluded). Call after :meth:`assign`
        with the same positions.
        """
        h = self.h if h is None else float(h)
        if h > self.cs:
            raise ValueError(f"search radius {h} exceeds the cell size {self.cs}")
        n = self.n
        h2 = h * h
        _count_neighbours(x, n, self.cell, self.dims, self.start, self.order, h2, self.counts)
        total = _prefix(self.counts, n, self.nb_start)
        if self.nb_index.size < total:
            self.nb_index = np.zeros(int(total * 1.25) + 16, dtype=np.int32)
        _fill_neighbours(x, n, self.cell, self.dims, self.start, self.order, h2,
                         self.nb_start, self.nb_index)
        return self.nb_start[: n + 1], self.nb_index[:total]
