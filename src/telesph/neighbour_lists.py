"""The neighbour lists of a run (paper steps 1 and 2): when to rebuild, and the build.

A :class:`NeighbourLists` owns the bucket grid, the CSR lists (``start``,
``index``) and their bookkeeping: how many builds so far (memory is sorted
by cell every ``sort_every``-th), the particle generation they were built
for, and, with a skin, the positions they were built from. Lists built
within (1 + skin) h stay valid until some particle has moved more than
skin h / 2 since the build.

Two kinds of lists: *full* lists (every pair in both particles' rows, what
the body stages and the skin's separate density pass read), and, for scenes
without bodies and without a skin, *pair* lists (each pair once,
:mod:`telesph.pair_scan`), half the work of the scan and the force pass.
``start`` / ``index`` are the full lists (None with pair lists: their rows
are in ``pairs``); ``wall_start`` / ``wall_index`` the walls' rows in either
kind.
"""

from __future__ import annotations

import numpy as np

from .grid import MAX_CELLS, BucketGrid, cells_over, max_displacement2
from .pair_scan import PairScan
from .particles import TRANSIENT, Particles

# Search 5^d cells of side h/2: 42 % fewer candidates than 3^d cells of side h,
# measured 1.7x faster neighbour search on the 50k 3D dam break.
GRID_REACH = 2


class NeighbourLists:
    """The lists of pairs within (1 + skin) h and when to build them again."""

    def __init__(self, dim: int, h: float, box_lo: np.ndarray, box_hi: np.ndarray, skin: float,
                 sort_every: int, wall_lists: bool, pairs: bool = False):
        """``h`` m; the grid spans the box [box_lo, box_hi] (3,) m plus 2 h; ``wall_lists``:
        wall particles get lists of their fluid and body neighbours (extrapolated walls);
        ``pairs``: pair lists (each pair once; skin 0 only) instead of full lists."""
        if pairs and skin > 0:
            raise ValueError("pair lists are built at every step: skin 0 only")
        self.h = h
        self.skin = float(skin)
        self.radius = (1.0 + self.skin) * h  # m, pairs kept in the lists
        self.sort_every = sort_every
        self.wall_lists = wall_lists
        lo, hi = box_lo - 2.0 * h, box_hi + 2.0 * h
        if cells_over(dim, self.radius / GRID_REACH, lo, hi) > MAX_CELLS:
            lo = hi = None  # a domain too large to grid: fit the grid to the particles instead
        self.grid = BucketGrid(dim, self.radius, lo=lo, hi=hi, reach=GRID_REACH)
        self.pairs = PairScan(self.grid) if pairs else None
        self.start = np.zeros(1, dtype=np.int64)  # (n + 1,) CSR row starts
        self.index = np.zeros(0, dtype=np.int32)  # neighbour rows
        self.wall_start, self.wall_index = self.start, self.index  # the walls' rows
        self.builds = 0  # builds so far
        self.generation = -1  # particles.generation at the last build; -1: none yet
        self.from_state = False  # build the lists of a restored state as they were
        self.rebuilt = False  # the lists were built in this step
        self._active = np.zeros(0, dtype=np.bool_)  # scratch: particles that get a list
        self._walls = np.zeros(0, dtype=np.bool_)  # scratch: the wall particles

    def valid(self, P: Particles) -> bool:
        """Whether the lists of the last build still hold every pair within h: the same
        particles, none moved more than skin h / 2 since."""
        if self.skin <= 0 or self.generation != P.generation:
            return False
        half_skin = 0.5 * self.skin * self.h
        return max_displacement2(P.arrays["x"], P.arrays["x_list"], P.n) <= half_skin**2

    def bucket(self, P: Particles) -> None:
        """Step 1, when the lists need a new build: bucket (and every sort_every-th build,
        sort memory by cell) and record the positions the lists are built from."""
        self.rebuilt = False
        if self.from_state:  # a restored state: its lists, from its x_list, no sort
            self.grid.assign(P.arrays["x_list"], P.n)
        elif self.valid(P):
            return
        else:
            phase = P.arrays["phase"] if self.pairs is not None else None
            order = self.grid.assign(P.arrays["x"], P.n, phase)
            if self.builds % self.sort_every == 0:
                P.permute(order, skip=TRANSIENT | {"x_list"})
                self.grid.mark_sorted()
            self.builds += 1
            if self.skin > 0:
                P.arrays["x_list"][: P.n] = P.arrays["x"][: P.n]
        self.rebuilt = True
        self.generation = P.generation

    def find(self, P: Particles, density: tuple | None = None) -> None:
        """Step 2, after a bucketing that built: the lists, from the positions of the build.

        ``density`` ``(mode, kc)``: sum the fluid and body densities into ``rho``
        during the scan (step 3, :meth:`BucketGrid.neighbours`); only without a
        skin, where every step builds the lists from the current positions.
        """
        if density is not None and self.skin > 0:
            raise ValueError("density in the scan needs lists built at every step (skin 0)")
        if not self.rebuilt:
            return
        self.from_state = False
        x = P.arrays["x_list"] if self.skin > 0 else P.arrays["x"]
        dens = None if density is None else (density[0], P.arrays["m"], P.arrays["vol"],
                                             density[1], P.arrays["rho"])
        if self.pairs is not None:
            S = self.pairs
            S.scan(x, P.arrays["phase"], self.wall_lists, density=dens)
            self.start = self.index = None  # no full lists: the pair rows are in S
            self.wall_start, self.wall_index = S.wall_start, S.wall_index
            return
        if self._active.size < P.n:
            self._active = np.zeros(P.capacity, dtype=np.bool_)
            self._walls = np.zeros(P.capacity, dtype=np.bool_)
        # wall particles are sources only: they need no list of their own, except with
        # extrapolated wall pressure, where each gathers from the fluid and body particles
        # within h: read off those particles' lists (no scan of the walls' cells)
        phase = P.arrays["phase"][: P.n]
        active = np.greater_equal(phase, 0, out=self._active[: P.n])
        walls = np.less(phase, 0, out=self._walls[: P.n]) if self.wall_lists else None
        self.start, self.index = self.grid.neighbours(x, active, gather=walls, density=dens)
        self.wall_start, self.wall_index = self.start, self.index

    def entries(self) -> int:
        """Neighbour entries the lists hold: every pair twice in full lists; in pair lists
        each pair once, the pairs across chunks twice and the wall neighbours once."""
        if self.pairs is not None:
            return int(self.pairs.totals.sum())
        return int(self.start[self.grid.n])

    def state(self, P: Particles) -> np.ndarray:
        """Checkpoint state: [builds, 1 if the lists in use were built from x_list]."""
        kept = int(self.skin > 0 and self.generation == P.generation)
        return np.array([self.builds, kept], dtype=np.int64)

    def restore(self, builds: int, kept: bool) -> None:
        """Continue from a checkpoint's state: its build count, and whether its lists must
        be built again from its x_list (same pairs in the same order: bitwise continuation)."""
        self.builds = builds
        self.from_state = self.skin > 0 and kept
