"""Each pair once: the neighbour scan of scenes without bodies (paper steps 1-3).

The full lists of :meth:`telesph.grid.BucketGrid.neighbours` hold every pair
twice (i lists j, j lists i) and every kernel gathers over them. Here each
pair of non-wall particles is found and stored once, by the particle that
comes first in cell order, and the passes over the pairs scatter to both
ends: half the scan's candidates, half the pair evaluations.

Layout. The grid sorts the wall particles first (cell by cell), then the
non-wall ones (:meth:`BucketGrid.assign` with ``phase``), so each stencil row
is two contiguous ranges of ``order``: its walls and its non-walls. The
non-wall positions are cut into ``K`` chunks of consecutive positions with
equal particle counts (:func:`chunk_bounds`; ``K`` depends on the particle
count only, never on the thread count, so results are bitwise the same at
every thread count). A thread owns whole chunks (spread along the cell order:
:func:`spread`) and writes only to its own chunk's particles. Particle i's row
(:class:`PairScan`, read where the scan wrote it) holds two parts:

- its *own* pairs, the non-wall particles of its chunk ahead of it in cell
  order (the 12 of the 25 stencil rows above it in (z, y), and its own row
  after it), stored here only: a pass adds to both i and j.
- its *gathered* pairs, added to i only: every wall particle within h (the
  walls keep no lists: a full-stencil scan of the rows' wall ranges), and
  the non-wall particles within h in other chunks (found from both sides,
  each side adding to its own particle; about 1 % of the pairs per chunk
  boundary in the 3D dam break).

With extrapolated wall pressure the walls get the CSR lists of their non-wall
neighbours (``wall_start``, ``wall_index``; empty rows elsewhere), read off the
gathered parts by symmetry, in cell order. A pair within h is found exactly
once per side that must see it; tests compare the union against scipy's
cKDTree and the sums against the full lists' to round-off.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .grid import BucketGrid, csr_offsets, stencil
from .kernels import KC_SIZE, w_density
from .parallel import parallel_kernel, serial_kernel

# Chunks: a power of two up to MAX_CHUNKS, at least CHUNK_PARTICLES non-wall particles
# each. More chunks mean more threads can work at once, and more pairs found from both
# sides (those across a chunk boundary).
MAX_CHUNKS = 8
CHUNK_PARTICLES = 1000


def chunk_bounds(first: int, n: int) -> np.ndarray:
    """Order positions (K + 1,) int64 cutting the non-wall positions [first, n) into K
    chunks of equal counts; K from the count alone (see :data:`MAX_CHUNKS`)."""
    count = n - first
    k = 1
    while 2 * k <= MAX_CHUNKS and count >= 2 * k * CHUNK_PARTICLES:
        k *= 2
    return first + (np.arange(k + 1, dtype=np.int64) * count) // k


@njit(inline="always", cache=True)
def spread(k, count):
    """The chunk that the k-th iteration of a loop over ``count`` (a power of two) chunks
    takes: k's bits reversed, so that prange's consecutive runs of iterations (one per
    thread) hold chunks from all over the cell order (0, 4, 2, 6, 1, 5, 3, 7 for 8): the
    work per chunk differs along it (walls at the bottom, the free surface on top)."""
    r = 0
    bit = 1  # (k is read only: it may be a prange index, which numba forbids writing)
    step = count >> 1
    while step > 0:
        if k & bit:
            r += step
        bit <<= 1
        step >>= 1
    return r


@njit(inline="always", cache=True)
def _dist2(x, j, xi0, xi1, xi2):
    rx = xi0 - x[j, 0]
    ry = xi1 - x[j, 1]
    rz = xi2 - x[j, 2]
    return rx * rx + ry * ry + rz * rz


@njit(inline="always", cache=True)
def _density_term(dens_mode, m, vol, j, r2, kc):
    """m_j W (mode 0) or V_j W (mode 1) at distance sqrt(r2); 0 without a density."""
    if dens_mode < 0:
        return 0.0
    return (m[j] if dens_mode == 0 else vol[j]) * w_density(math.sqrt(r2), kc)


@parallel_kernel
def _scan_pairs(x, cell, dims, reach, start, order, chunks, h2, cap, totals, owns, padded,
                walls_seen, dens_mode, m, vol, kc, rho):
    """Write each non-wall particle's own pairs into ``padded[i * cap:]`` from the front and
    its gathered pairs from the back; their counts into ``owns[i]`` and ``totals[i]``
    (own + gathered; 0 for walls), its wall neighbours' count into ``walls_seen[i]``.

    ``start`` (2 ncells + 1): the walls' cell starts in ``order``, then the
    non-walls'. ``dens_mode`` 0 / 1 also sums the density (mass / rest-volume
    summation, as :func:`telesph.fluid.density`) into ``rho``, scattering
    each own pair to both particles; -1: no density. A total above ``cap``
    means the caller must widen the rows and scan again.
    """
    nx, ny, nz = dims[0], dims[1], dims[2]
    nc = nx * ny * nz
    w0 = w_density(0.0, kc)
    for s in prange(chunks[0]):  # the walls: no rows of their own
        i = order[s]
        totals[i] = 0
        owns[i] = 0
        walls_seen[i] = 0
    for k in prange(chunks.size - 1):
        t = spread(k, chunks.size - 1)
        s0 = chunks[t]
        s1 = chunks[t + 1]
        if dens_mode >= 0:
            for s in range(s0, s1):
                rho[order[s]] = 0.0
        for s in range(s0, s1):
            i = order[s]
            base = i * cap
            own = 0
            back = 0
            nw = 0
            mi = 0.0
            sr = 0.0
            if dens_mode >= 0:
                mi = m[i] if dens_mode == 0 else vol[i]
                sr = mi * w0
            iy, iz, x0, x1 = stencil(cell[i], dims, reach)
            xi0 = x[i, 0]
            xi1 = x[i, 1]
            xi2 = x[i, 2]
            for jz in range(max(iz - reach, 0), min(iz + reach + 1, nz)):
                for jy in range(max(iy - reach, 0), min(iy + reach + 1, ny)):
                    row = (jz * ny + jy) * nx
                    for q in range(start[row + x0], start[row + x1 + 1]):  # walls
                        j = order[q]
                        r2 = _dist2(x, j, xi0, xi1, xi2)
                        if r2 <= h2:
                            if own + back < cap:
                                padded[base + cap - 1 - back] = j
                            back += 1
                            nw += 1
                            sr += _density_term(dens_mode, m, vol, j, r2, kc)
                    lo = start[nc + row + x0]
                    hi = start[nc + row + x1 + 1]
                    ahead = jz > iz or (jz == iz and jy > iy)
                    if ahead or (jz == iz and jy == iy):
                        first = lo if ahead else s + 1
                        for q in range(first, hi):
                            j = order[q]
                            r2 = _dist2(x, j, xi0, xi1, xi2)
                            if r2 <= h2:
                                if q < s1:  # own pair
                                    if own + back < cap:
                                        padded[base + own] = j
                                    own += 1
                                else:
                                    if own + back < cap:
                                        padded[base + cap - 1 - back] = j
                                    back += 1
                                if dens_mode >= 0:
                                    w = w_density(math.sqrt(r2), kc)
                                    sr += (m[j] if dens_mode == 0 else vol[j]) * w
                                    if q < s1:
                                        rho[j] += mi * w
                    # behind i: only what another chunk holds (its own pairs listed i's)
                    for q in range(lo, min(hi, s0)):
                        j = order[q]
                        r2 = _dist2(x, j, xi0, xi1, xi2)
                        if r2 <= h2:
                            if own + back < cap:
                                padded[base + cap - 1 - back] = j
                            back += 1
                            sr += _density_term(dens_mode, m, vol, j, r2, kc)
            if dens_mode >= 0:
                rho[i] += sr
            totals[i] = own + back
            owns[i] = own
            walls_seen[i] = nw
        if dens_mode == 1:
            for s in range(s0, s1):
                i = order[s]
                rho[i] = m[i] / vol[i] * rho[i]


@parallel_kernel
def _compact_pairs(n, cap, nb_start, owns, padded, nb_mid, nb_index):
    """Copy each row's own pairs, then its gathered ones (in the order found), from the
    padded rows to a CSR list; ``nb_mid[i]`` = start of row i's gathered part."""
    for i in prange(n):
        s = nb_start[i]
        own = owns[i]
        nb_mid[i] = s + own
        base = i * cap
        for k in range(own):
            nb_index[s + k] = padded[base + k]
        for g in range(nb_start[i + 1] - s - own):
            nb_index[s + own + g] = padded[base + cap - 1 - g]


@serial_kernel
def _wall_rows(n, order, first, rows, cap, owns, totals, walls_seen, phase, wall_start, fill,
               wall_index):
    """The walls' CSR lists by symmetry: row w lists the non-wall particles that gathered
    wall particle w, in cell order (``wall_index`` must hold sum(walls_seen) entries);
    returns the walls' entry count."""
    wall_start[: n + 1] = 0
    for fill_pass in range(2):  # count, then fill
        if fill_pass == 1:
            csr_offsets(n, wall_start)
            fill[:n] = wall_start[:n]
        for s in range(first, n):
            i = order[s]
            if walls_seen[i] == 0:
                continue
            top = i * cap + cap - 1
            for g in range(totals[i] - owns[i]):
                j = rows[top - g]
                if phase[j] < 0:
                    if fill_pass == 0:
                        wall_start[j + 1] += 1
                    else:
                        wall_index[fill[j]] = i
                        fill[j] += 1
    return wall_start[n]


class PairScan:
    """The pair lists of a :class:`BucketGrid` sorted walls first, and their buffers.

    After :meth:`scan`: particle i's row is ``rows[i * cap:(i + 1) * cap]``,
    its ``owns[i]`` own pairs from the front, then its ``totals[i] - owns[i]``
    gathered pairs from the back (``rows[i * cap + cap - 1 - g]``, in the order
    found): the rows are read where the scan wrote them, without a copy into
    a CSR list (:meth:`csr` makes one, for inspection); ``order`` and
    ``chunks`` the cell order and chunk bounds the passes iterate;
    ``wall_start`` / ``wall_index`` the walls' CSR lists (when asked for).
    """

    def __init__(self, grid: BucketGrid):
        self.grid = grid
        self.cap = 16
        self._rows = np.zeros(0, dtype=np.int32)
        self._totals = np.zeros(0, dtype=np.int64)
        self._owns = np.zeros(0, dtype=np.int64)
        self._seen = np.zeros(0, dtype=np.int32)
        self._wall_start = np.zeros(1, dtype=np.int64)
        self._wall_fill = np.zeros(0, dtype=np.int64)
        self._wall_index = np.zeros(0, dtype=np.int32)
        self._no_kernel = np.zeros(KC_SIZE)
        self.rows = self._rows
        self.totals = self._totals
        self.owns = self._owns
        self.order = np.zeros(0, dtype=np.int64)
        self.chunks = np.zeros(2, dtype=np.int64)
        self.wall_start = self._wall_start[:1]
        self.wall_index = self._wall_index

    def _ensure(self, n: int) -> None:
        if self._owns.size < n:
            size = max(n, 2 * self._owns.size)
            self._totals = np.zeros(size, dtype=np.int64)
            self._owns = np.zeros(size, dtype=np.int64)
            self._seen = np.zeros(size, dtype=np.int32)
            self._wall_start = np.zeros(size + 1, dtype=np.int64)
            self._wall_fill = np.zeros(size, dtype=np.int64)

    def scan(self, x: np.ndarray, phase: np.ndarray, wall_lists: bool,
             density: tuple | None = None) -> None:
        """Steps 2 (and 3): the pair lists of the particles the grid bucketed last (with
        ``phase``), from positions ``x``; ``density`` ``(mode, m, vol, kc, rho)`` also
        sums the non-wall densities into ``rho``; ``wall_lists``: the walls' lists too."""
        g = self.grid
        n = g.n
        if not g.walls_first:
            raise ValueError("the pair scan needs a grid bucketed walls first (assign(phase=))")
        self._ensure(n)
        first = int(g.start[g.ncells])  # the walls' count: their positions come first
        self.chunks = chunk_bounds(first, n)
        self.order = g.order[:n]
        totals, owns, seen = self._totals[:n], self._owns[:n], self._seen[:n]
        if density is None:
            none = np.zeros(1, dtype=x.dtype)
            density = (-1, none, none, self._no_kernel, none)
        h2 = g.h * g.h
        while True:
            if self._rows.size < n * self.cap:
                self._rows = np.zeros(n * self.cap, dtype=np.int32)
            _scan_pairs(x, g.cell, g.dims, g.reach, g.start, g.order, self.chunks, h2,
                        self.cap, totals, owns, self._rows, seen, *density)
            most = int(totals.max()) if n else 0
            if most <= self.cap:
                break
            self.cap = most + max(4, most // 8)  # a row overflowed: widen the rows, rescan
        self.rows, self.totals, self.owns = self._rows, totals, owns
        if wall_lists:
            ws = self._wall_start[: n + 1]
            entries = int(seen.sum())  # each non-wall particle's wall neighbours
            if self._wall_index.size < entries:
                self._wall_index = np.zeros(int(entries * 1.25) + 16, dtype=np.int32)
            total = _wall_rows(n, g.order, first, self.rows, self.cap, owns, totals, seen, phase,
                               ws, self._wall_fill, self._wall_index)
            self.wall_start, self.wall_index = ws, self._wall_index[:total]
        else:
            self._wall_start[: n + 1] = 0
            self.wall_start, self.wall_index = self._wall_start[: n + 1], self._wall_index[:0]

    def csr(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The rows as a CSR list ``(start (n + 1,), mid (n,), index)``: row i is
        ``index[start[i]:start[i + 1]]``, its own pairs before ``mid[i]``."""
        n = self.totals.size
        start = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(self.totals, out=start[1:])
        mid = np.zeros(n, dtype=np.int64)
        index = np.zeros(int(start[n]), dtype=np.int32)
        _compact_pairs(n, self.cap, start, self.owns, self.rows, mid, index)
        return start, mid, index
