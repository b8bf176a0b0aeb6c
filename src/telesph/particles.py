"""Particle state as a structure of flat arrays, with growable capacity.

Positions, velocities and accelerations are stored as ``(capacity, 3)``
arrays in every dimension (z = 0 in 2D), so one compiled kernel serves 2D and
3D; the public views ``x``, ``v``, ``a`` are ``(n, dim)``. Only the first ``n``
rows are live. Phases: ``PHASE_FLUID`` (0), ``PHASE_WALL`` (-1, static
boundary particles) and body k > 0 (the bodies issue). Units are SI.
"""

from __future__ import annotations

import numpy as np
from numba import prange

from .parallel import parallel_kernel

PRECISIONS = {"float64": np.float64, "float32": np.float32}  # solver.precision

PHASE_FLUID = 0
PHASE_WALL = -1
# body k (k = 1, 2, ...) has phase k

# name -> (per-particle shape suffix, dtype kind): "f" follows the precision.
FIELDS: dict[str, tuple[tuple[int, ...], str]] = {
    "x": ((3,), "f"),  # position, m
    "v": ((3,), "f"),  # velocity, m/s
    "a": ((3,), "f"),  # acceleration, m/s^2
    "m": ((), "f"),  # mass, kg (walls: rho0 V_b)
    "rho": ((), "f"),  # summed density, kg/m^3
    "p": ((), "f"),  # pressure toward fluid (and the particle's own), Pa
    "p_bb": ((), "f"),  # body particles: pressure toward other body particles, Pa
    "rho0": ((), "f"),  # current rest density (density threshold) toward fluid, kg/m^3
    "rho0_bb": ((), "f"),  # body particles: threshold toward body particles, kg/m^3
    "rho0_base": ((), "f"),  # base rest density, kg/m^3
    "vol": ((), "f"),  # rest volume in density sums (volume summation), m^d
    "ldens": ((), "f"),  # body particles: L^dens (8)-(10); 1 otherwise
    "phase": ((), "i4"),  # 0 fluid, -1 wall, k > 0 body k
    "pinned": ((), "?"),  # skips integration, collisions and walls
    "pid": ((), "i8"),  # stable id, for ParaView and for following particles
    "x_list": ((3,), "f"),  # position at the last neighbour-list build (solver.skin), m
}


@parallel_kernel
def _gather_rows(arrays, order, n, scratch):
    """scratch[k][:n] <- arrays[k][order[:n]] for each array of a tuple of same-typed ones."""
    for i in prange(n):
        j = order[i]
        for k in range(len(arrays)):
            scratch[k][i] = arrays[k][j]


# Recomputed by every step before they are read (steps 3, 6, 7-11): the per-step
# reordering (step 1) need not carry them.
TRANSIENT = frozenset({"a", "rho", "p", "p_bb"})


class Particles:
    """All particles of a scene, fluid, wall and body alike.

    Attributes ``_x, _v, ...`` hold the full capacity; ``n`` rows are live.
    """

    def __init__(self, dim: int, dtype=np.float64, capacity: int = 0):
        if dim not in (2, 3):
            raise ValueError(f"dim = {dim}: allowed 2 or 3")
        self.dim = dim
        self.dtype = np.dtype(dtype)
        if self.dtype not in (np.dtype(np.float32), np.dtype(np.float64)):
            raise ValueError(f"precision {self.dtype}: allowed float32 or float64")
        self.n = 0
        self.capacity = 0
        self._next_pid = 0
        self.generation = 0  # counts adds and removals (neighbour lists must be rebuilt)
        self.arrays: dict[str, np.ndarray] = {}
        self._scratch: dict[str, np.ndarray] = {}
        self._allocate(max(capacity, 16))

    def _field_dtype(self, kind: str) -> np.dtype:
        return self.dtype if kind == "f" else np.dtype(kind)

    def _allocate(self, capacity: int) -> None:
        new = {}
        for name, (shape, kind) in FIELDS.items():
            arr = np.zeros((capacity, *shape), dtype=self._field_dtype(kind))
            if name in self.arrays:
                arr[: self.n] = self.arrays[name][: self.n]
            new[name] = arr
        self.arrays = new
        self.capacity = capacity

    def reserve(self, capacity: int) -> None:
        """Grow storage to hold at least ``capacity`` particles (amortised doubling)."""
        if capacity > self.capacity:
            self._allocate(max(capacity, 2 * self.capacity))

    def add(
        self,
        x: np.ndarray,
        mass: np.ndarray | float,
        rest_density: np.ndarray | float,
        phase: int,
        v: np.ndarray | None = None,
        pinned: np.ndarray | bool = False,
    ) -> slice:
        """Append particles at positions ``x`` (k, dim) m; returns the slice they occupy."""
        x = np.asarray(x, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != self.dim:
            raise ValueError(f"positions must have shape (k, {self.dim}), got {x.shape}")
        k = x.shape[0]
        self.reserve(self.n + k)
        s = slice(self.n, self.n + k)
        A = self.arrays
        A["x"][s] = 0.0
        A["x"][s, : self.dim] = x
        A["v"][s] = 0.0
        if v is not None:
            A["v"][s, : self.dim] = np.broadcast_to(np.asarray(v, dtype=np.float64), (k, self.dim))
        A["a"][s] = 0.0
        A["m"][s] = mass
        A["rho0"][s] = rest_density
        A["rho0_bb"][s] = rest_density
        A["rho0_base"][s] = rest_density
        A["vol"][s] = A["m"][s] / A["rho0"][s]
        A["ldens"][s] = 1.0
        A["rho"][s] = rest_density
        A["p"][s] = 0.0
        A["p_bb"][s] = 0.0
        A["phase"][s] = phase
        A["pinned"][s] = pinned
        A["pid"][s] = np.arange(self._next_pid, self._next_pid + k)
        A["x_list"][s] = 0.0  # meaningless until the next build (generation changed)
        self._next_pid += k
        self.n += k
        self.generation += 1
        return s

    @property
    def ids_issued(self) -> int:
        """One past the largest stable id given out so far (ids are never reused)."""
        return self._next_pid

    def permute(self, order: np.ndarray, skip: frozenset = frozenset()) -> None:
        """Reorder the live particles so that new row i is old row ``order[i]``.

        Each field is gathered into a spare buffer that then becomes the field
        (the old one becomes the spare): hold no reference to a field array
        across a call. Fields named in ``skip`` are left as they are (garbage
        afterwards).
        """
        n = self.n
        groups: dict[tuple, list[str]] = {}
        for name, arr in self.arrays.items():
            if name in skip:
                continue
            groups.setdefault((arr.dtype.str, arr.ndim), []).append(name)
            scratch = self._scratch.get(name)
            if scratch is None or scratch.shape != arr.shape:
                self._scratch[name] = np.empty_like(arr)
        for names in groups.values():
            arrays = tuple(self.arrays[k] for k in names)
            scratch = tuple(self._scratch[k] for k in names)
            _gather_rows(arrays, order, n, scratch)
            for k in names:
                self.arrays[k], self._scratch[k] = self._scratch[k], self.arrays[k]

    def keep(self, rows: np.ndarray) -> None:
        """Keep only the live particles at ``rows`` (in that order); the rest are removed."""
        rows = np.ascontiguousarray(rows, dtype=np.int64)
        if rows.size and (rows.min() < 0 or rows.max() >= self.n):
            raise IndexError("rows outside the live particles")
        self.n = len(rows)
        self.permute(rows)
        self.generation += 1

    def __getitem__(self, name: str) -> np.ndarray:
        """Live view of one field: vectors as (n, dim), scalars as (n,)."""
        arr = self.arrays[name][: self.n]
        if FIELDS[name][0] == (3,):
            return arr[:, : self.dim]
        return arr

    @property
    def x(self) -> np.ndarray:
        """Positions (n, dim), m."""
        return self["x"]

    @property
    def v(self) -> np.ndarray:
        """Velocities (n, dim), m/s."""
        return self["v"]

    def mask(self, phase: int) -> np.ndarray:
        """Boolean mask (n,) of the live particles of one phase."""
        return self.arrays["phase"][: self.n] == phase

    def moving(self) -> np.ndarray:
        """Mask (n,) of the live particles that are integrated (not wall, not pinned)."""
        return (self.arrays["phase"][: self.n] != PHASE_WALL) & ~self.arrays["pinned"][: self.n]

    def count(self, phase: int) -> int:
        """Number of live particles of one phase."""
        return int(np.count_nonzero(self.mask(phase)))

    def state(self) -> dict[str, np.ndarray]:
        """Copies of every live field (for checkpoints and comparisons)."""
        return {name: arr[: self.n].copy() for name, arr in self.arrays.items()}
