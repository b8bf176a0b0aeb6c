"""Bucket (uniform grid) neighbour search (paper 3.1.3, steps 1 and 2).

Step 1 assigns every particle to a cubic cell of side >= h / reach and
counting-sorts the particles by cell; step 2 lists, for each particle, every
other particle closer than h (r <= h) from the (2 reach + 1)^d cells around
its own (the paper's own-and-adjacent buckets for reach 1; the solver uses
reach 2), as a CSR list (``start`` of length n + 1, ``index`` int32). The
candidates are scanned once: each particle writes into its own row of a
padded buffer (rows widened and the scan redone when one overflows, which
happens in the first steps only), then the rows are compacted into the CSR
list, in the same order as a count-then-fill search would give. Rows that
need only the scanned particles within h (the wall particles that gather
their pressure) are read off the scanned rows by symmetry, in grid order:
the list a scan of their cells would give, less the pairs among themselves.
Scenes without bodies bucket the wall particles first and find each pair
once instead (:mod:`telesph.pair_scan`).

Particles outside the grid box are clamped into its border cells. Clamping is
1-Lipschitz per axis, so two particles within h of each other still land in
the same or adjacent cells: the search stays exact, it only gets slower if
many particles leave the box. Non-finite positions go to cell 0 (the run's
divergence check reports them).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .kernels import KC_SIZE, w_density
from .parallel import WORK_SET, balanced_ranges, parallel_kernel, serial_kernel

MAX_CELLS = 1 << 26  # cells of one grid (its cell-start array: 8 B a cell)


def cells_over(dim: int, cell_size: float, lo, hi) -> float:
    """Cells (a float: no overflow) of a grid of ``cell_size`` over the box [lo, hi]."""
    with np.errstate(over="ignore", invalid="ignore"):
        span = np.maximum(np.asarray(hi, float)[:dim] - np.asarray(lo, float)[:dim], 0.0)
        return float(np.prod(np.floor(span / cell_size) + 1.0))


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


@parallel_kernel
def walls_first_keys(cell, phase, n, ncells, key):
    """Sort keys that put the wall particles (phase < 0) first: cell, or ncells + cell."""
    for i in prange(n):
        key[i] = cell[i] + (ncells if phase[i] >= 0 else 0)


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


@njit(inline="always", cache=True)
def stencil(c, dims, reach):
    """Cell c's y and z indices and the x range [x0, x1] of its stencil rows."""
    nx, ny = dims[0], dims[1]
    ix = c % nx
    return (c // nx) % ny, c // (nx * ny), max(ix - reach, 0), min(ix + reach, nx - 1)


@parallel_kernel
def _scan_neighbours(x, n, cell, dims, reach, start, order, active, gather, h2, cap, counts,
                     padded, gathered, dens_mode, m, vol, kc, rho):
    """Write the neighbours of each active particle i into ``padded[i * cap:]`` (at most
    ``cap``), their true count into ``counts[i + 1]`` (0 for inactive particles) and how
    many of them have ``gather`` set into ``gathered[i]``.

    With ``dens_mode`` 0 or 1 it also sums each active particle's density
    into ``rho`` as :func:`telesph.fluid.density` does (mode 0: mass, 1:
    rest-volume summation with masses ``m`` and volumes ``vol``, kernel
    ``kc``), over the same pairs in the same order, so bit for bit: step 3
    without a second pass over the lists. -1: no density.

    One pass over the candidates: a count above ``cap`` means the caller must
    retry with a larger ``cap``. Cells reach ``reach`` cells to each side (cell
    size >= h / reach). The cells along x of each (dy, dz) row are contiguous
    in cell order, so each row is one range of ``order``. (Cutting each row to
    the cells within h took a third of the candidates away and made the scan
    slower: the candidates are cheap, the loop exits are not.)
    """
    nx, ny, nz = dims[0], dims[1], dims[2]
    w0 = w_density(0.0, kc)
    ranges = balanced_ranges(active, n, WORK_SET)
    for t in prange(ranges.size - 1):
        for i in range(ranges[t], ranges[t + 1]):
            k = 0
            nw = 0
            base = i * cap
            if active[i]:
                sr = 0.0
                if dens_mode >= 0:  # (without a density the arrays are 1-element dummies)
                    sr = (m[i] if dens_mode == 0 else vol[i]) * w0
                iy, iz, x0, x1 = stencil(cell[i], dims, reach)
                xi0 = x[i, 0]
                xi1 = x[i, 1]
                xi2 = x[i, 2]
                for jz in range(max(iz - reach, 0), min(iz + reach + 1, nz)):
                    for jy in range(max(iy - reach, 0), min(iy + reach + 1, ny)):
                        row = (jz * ny + jy) * nx
                        for s in range(start[row + x0], start[row + x1 + 1]):
                            j = order[s]
                            rx = xi0 - x[j, 0]
                            ry = xi1 - x[j, 1]
                            rz = xi2 - x[j, 2]
                            r2 = rx * rx + ry * ry + rz * rz
                            if r2 <= h2 and j != i:
                                if k < cap:
                                    padded[base + k] = j
                                k += 1
                                nw += gather[j]
                                if dens_mode >= 0:
                                    w = w_density(math.sqrt(r2), kc)
                                    sr += (m[j] if dens_mode == 0 else vol[j]) * w
                if dens_mode >= 0:
                    rho[i] = sr if dens_mode == 0 else m[i] / vol[i] * sr
            counts[i + 1] = k
            gathered[i] = nw


@parallel_kernel
def max_displacement2(x, x_ref, n):
    """Largest squared distance (m^2) between the first n rows of ``x`` and ``x_ref``
    (inf where either is not finite)."""
    d2 = 0.0
    for i in prange(n):
        dx = x[i, 0] - x_ref[i, 0]
        dy = x[i, 1] - x_ref[i, 1]
        dz = x[i, 2] - x_ref[i, 2]
        di = dx * dx + dy * dy + dz * dz
        if not di < np.inf:  # NaN too
            di = np.inf
        d2 = max(d2, di)
    return d2


@parallel_kernel
def _compact(n, cap, nb_start, padded, active, nb_index):
    """Copy each active particle's neighbours from its padded row to its CSR range."""
    ranges = balanced_ranges(active, n, WORK_SET)
    for t in prange(ranges.size - 1):
        for i in range(ranges[t], ranges[t + 1]):
            if not active[i]:
                continue
            s = nb_start[i]
            base = i * cap
            for k in range(nb_start[i + 1] - s):
                nb_index[s + k] = padded[base + k]


@serial_kernel
def _count_gathered(n, order, cap, counts, padded, gathered, gather):
    """counts[j + 1] += the active rows that list j, for each j with ``gather`` set."""
    for s in range(n):
        i = order[s]
        if gathered[i] == 0:
            continue
        base = i * cap
        for k in range(counts[i + 1]):
            j = padded[base + k]
            if gather[j]:
                counts[j + 1] += 1


@serial_kernel
def _fill_gathered(n, order, cap, nb_start, padded, gathered, gather, fill, nb_index):
    """List, in each row j with ``gather`` set, the active particles that list j, in grid
    order (the order a scan of j's cells would give them)."""
    for s in range(n):
        i = order[s]
        if gathered[i] == 0:
            continue
        base = i * cap
        for k in range(nb_start[i + 1] - nb_start[i]):
            j = padded[base + k]
            if gather[j]:
                nb_index[fill[j]] = i
                fill[j] += 1


@serial_kernel
def csr_offsets(n, nb_start):
    """Turn the counts in nb_start[1:n+1] into CSR offsets; returns the total."""
    nb_start[0] = 0
    for i in range(n):
        nb_start[i + 1] += nb_start[i]
    return nb_start[n]


class BucketGrid:
    """Uniform grid of cells of side ``cell_size`` >= h / reach over an axis-aligned box.

    Neighbours are searched ``reach`` cells to each side (3^d cells for reach
    1, 5^d for reach 2: smaller cells, fewer candidates per particle).

    The box is fixed (the domain) or, with ``lo``/``hi`` None, refitted to the
    particles' bounding box at every :meth:`assign`. ``max_cells`` caps the
    cell count; particles beyond a capped box are clamped (still exact).
    Work arrays are kept between steps and grown, never shrunk.
    """

    def __init__(self, dim: int, h: float, lo=None, hi=None, cell_size: float | None = None,
                 reach: int = 1, max_cells: int = MAX_CELLS):
        self.dim = dim
        self.h = float(h)
        if reach < 1:
            raise ValueError(f"reach = {reach}: must be an integer >= 1")
        self.reach = int(reach)
        self.cs = float(cell_size if cell_size is not None else h / reach)
        if self.cs * self.reach < self.h * (1 - 1e-12):
            raise ValueError(f"cell size {self.cs} times reach {reach} must be >= the support "
                             f"radius {self.h}")
        self.fixed = lo is not None
        self.lo = np.zeros(3)
        self.dims = np.ones(3, dtype=np.int64)
        self.max_cells = int(max_cells)
        if self.fixed:
            self._fit(np.asarray(lo, float), np.asarray(hi, float))
        self.cell = np.zeros(0, dtype=np.int64)
        self._key = np.zeros(0, dtype=np.int64)
        self.walls_first = False  # the last assign sorted the wall particles first
        self.order = np.zeros(0, dtype=np.int64)
        self.start = np.zeros(1, dtype=np.int64)
        self._active = np.ones(0, dtype=np.bool_)
        self._no_gather = np.zeros(0, dtype=np.bool_)
        self._no_kernel = np.zeros(KC_SIZE)  # kernel constants when no density is summed
        self._gathered = np.zeros(0, dtype=np.int32)  # per active row: gather-set neighbours
        self.nb_start = np.zeros(1, dtype=np.int64)
        self.nb_index = np.zeros(0, dtype=np.int32)
        # neighbours are first written to rows of _cap slots per particle (one pass over the
        # candidates instead of a counting pass and a filling pass), then compacted
        self._cap = 16
        self._padded = np.zeros(0, dtype=np.int32)
        self.n = 0

    def _fit(self, lo: np.ndarray, hi: np.ndarray) -> None:
        self.lo[:] = 0.0
        self.dims[:] = 1
        span = np.maximum(hi[: self.dim] - lo[: self.dim], 0.0)
        with np.errstate(over="ignore", invalid="ignore"):
            cells = np.floor(span / self.cs) + 1.0  # float: no overflow for a huge box
        cells = np.where(np.isfinite(cells), np.minimum(cells, self.max_cells), self.max_cells)
        dims = np.maximum(cells.astype(np.int64), 1)
        while np.prod(dims.astype(np.float64)) > self.max_cells:
            dims = np.maximum(dims // 2, 1)
        self.lo[: self.dim] = lo[: self.dim]
        self.dims[: self.dim] = dims

    def _ensure(self, n: int, sorts: int = 1) -> None:
        if self.cell.size < n:
            cap = max(n, 2 * self.cell.size)
            self.cell = np.zeros(cap, dtype=np.int64)
            self._key = np.zeros(cap, dtype=np.int64)
            self.order = np.zeros(cap, dtype=np.int64)
            self.nb_start = np.zeros(cap + 1, dtype=np.int64)
        ncells = sorts * int(np.prod(self.dims))  # sorts = 2: the walls-first sort
        if self.start.size < ncells + 1:
            self.start = np.zeros(ncells + 1, dtype=np.int64)

    @property
    def ncells(self) -> int:
        """Number of cells of the current box."""
        return int(np.prod(self.dims))

    def assign(self, x: np.ndarray, n: int, phase: np.ndarray | None = None) -> np.ndarray:
        """Step 1: bucket the first n rows of ``x`` (capacity, 3). Returns ``order``.

        ``order[:n]`` lists particle indices cell by cell; apply it with
        ``Particles.permute`` to sort memory, then call :meth:`assign` again.
        With ``phase`` (n,), the wall particles (phase < 0) come first, cell by
        cell, then the others: ``start[c]`` is wall cell c's first slot and
        ``start[ncells + c]`` non-wall cell c's (the pair scan's layout,
        :mod:`telesph.pair_scan`).
        """
        if not self.fixed and n > 0:
            live = x[:n, : self.dim]
            finite = np.isfinite(live).all(axis=1)
            if finite.any():
                self._fit(live[finite].min(axis=0), live[finite].max(axis=0))
        self._ensure(n, 1 if phase is None else 2)
        ncells = self.ncells
        cell_ids(x, n, self.lo, 1.0 / self.cs, self.dims, self.cell)
        self.walls_first = phase is not None
        if self.walls_first:
            walls_first_keys(self.cell, phase, n, ncells, self._key)
            counting_sort(self._key, n, 2 * ncells, self.start, self.order)
        else:
            counting_sort(self.cell, n, ncells, self.start, self.order)
        self.n = n
        return self.order[:n]

    def mark_sorted(self) -> None:
        """Record that the particles were permuted by ``order``: cells follow, order = identity."""
        n = self.n
        self.cell[:n] = self.cell[:n][self.order[:n]]
        self.order[:n] = np.arange(n)

    def neighbours(self, x: np.ndarray, active: np.ndarray | None = None,
                   h: float | None = None, gather: np.ndarray | None = None,
                   density: tuple | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Step 2: CSR neighbour lists of the bucketed particles, for r <= h.

        Returns ``(start, index)``: particle i's neighbours are
        ``index[start[i]:start[i+1]]`` (self excluded). Only particles with
        ``active[i]`` (bool, n) get a list from a scan of their cells (default:
        all); every particle can appear in a list. Particles with ``gather[i]``
        (bool, n; not active) get the list of the *active* particles within h,
        read off the active lists by symmetry instead of a scan (wall particles
        that gather their pressure: no wall-wall pairs, no scan). ``density``
        ``(mode, m, vol, kc, rho)``: also sum the active particles' density into
        ``rho`` during the scan (see :func:`_scan_neighbours`). Call after
        :meth:`assign` with the same positions.
        """
        if self.walls_first:
            raise ValueError("full lists need a grid bucketed without phase")
        h = self.h if h is None else float(h)
        if h > self.cs * self.reach * (1 + 1e-12):
            raise ValueError(f"search radius {h} exceeds cell size x reach {self.cs * self.reach}")
        n = self.n
        h2 = h * h
        if active is None:
            active = self._all_active(n)
        if gather is None:
            gather = self._none_gather(n)
        if self._gathered.size < n:
            self._gathered = np.zeros(max(n, 2 * self._gathered.size), dtype=np.int32)
        gathered = self._gathered[:n]
        args = (x, n, self.cell, self.dims, self.reach, self.start, self.order, active, gather,
                h2)
        if density is None:  # dummies of the types a density call has: one signature
            none = np.zeros(1, dtype=x.dtype)
            density = (-1, none, none, self._no_kernel, none)
        while True:
            if self._padded.size < n * self._cap:
                self._padded = np.zeros(n * self._cap, dtype=np.int32)
            _scan_neighbours(*args, self._cap, self.nb_start, self._padded, gathered,
                             *density)
            most = int(self.nb_start[1: n + 1].max()) if n else 0
            if most <= self._cap:
                break
            self._cap = most + max(4, most // 8)  # a row overflowed: widen the rows, rescan
        by_symmetry = bool(gathered.any())
        if by_symmetry:
            _count_gathered(n, self.order, self._cap, self.nb_start, self._padded, gathered,
                            gather)
        total = csr_offsets(n, self.nb_start)
        if self.nb_index.size < total:
            self.nb_index = np.zeros(int(total * 1.25) + 16, dtype=np.int32)
        _compact(n, self._cap, self.nb_start, self._padded, active, self.nb_index)
        if by_symmetry:
            fill = self.nb_start[:n].copy()
            _fill_gathered(n, self.order, self._cap, self.nb_start, self._padded, gathered,
                           gather, fill, self.nb_index)
        return self.nb_start[: n + 1], self.nb_index[:total]

    def _all_active(self, n: int) -> np.ndarray:
        if self._active.size < n:
            self._active = np.ones(max(n, 2 * self._active.size), dtype=np.bool_)
        return self._active[:n]

    def _none_gather(self, n: int) -> np.ndarray:
        if self._no_gather.size < n:
            self._no_gather = np.zeros(max(n, 2 * self._no_gather.size), dtype=np.bool_)
        return self._no_gather[:n]
