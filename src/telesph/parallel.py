"""Thread count and the serial switch for every parallel numba kernel.

Every hot loop in telesph is written once and compiled twice: a
``parallel=True`` variant (``prange`` spreads over threads) and a serial
variant (``prange`` runs as ``range``). :func:`set_serial` flips all kernels
at once, so "is it the threads?" is a one-line experiment, and results at a
fixed thread count are reproducible. Both variants are cached on disk
(``cache=True``) under distinct names, so neither recompiles in a new process.

:func:`configure_runtime` (run when this module is imported, before any kernel)
shortens how long OpenMP threads spin at the end of a parallel loop before
they sleep, so that a run beside other busy processes keeps its share of the
cores (benchmarks/shared.py measures it).
"""

from __future__ import annotations

import os
import types
from collections.abc import Callable

import numba
import numpy as np

_state = {"serial": False, "set_in_environment": ()}

# Environment variables that set how OpenMP threads wait; if the user set any, telesph
# sets none. GOMP_SPINCOUNT is libgomp's (numba's "omp" layer on Linux), KMP_BLOCKTIME
# Intel's / LLVM's.
WAIT_VARIABLES = ("OMP_WAIT_POLICY", "GOMP_SPINCOUNT", "KMP_BLOCKTIME")
# libgomp's spin rounds before a waiting thread sleeps (its own default: 300,000). Picked as
# the best of 1,000 / 3,000 / 10,000 / passive in one exploratory run of benchmarks/shared.py
# (near the full spin's quiet speed, its share beside a busy process); the committed run's
# numbers, where 1,000 kept a little more, are in docs/performance.md.
DEFAULT_SPINCOUNT = "3000"


def configure_runtime(environ=os.environ) -> dict[str, str]:
    """Set ``GOMP_SPINCOUNT`` to :data:`DEFAULT_SPINCOUNT` unless the user set one of
    :data:`WAIT_VARIABLES`; returns the wait variables in force.

    Effective only before the OpenMP runtime starts (the first parallel
    kernel of the process): telesph calls it on import. With libgomp's own
    default a waiting thread spins for milliseconds; beside another busy
    process it burns the time slice its partner needs, and the shipped 2D dam
    break fell to a twentieth of its quiet speed. Other OpenMP runtimes
    (Intel's, LLVM's) ignore the variable: set ``OMP_WAIT_POLICY=PASSIVE`` there.
    """
    if not any(k in environ for k in WAIT_VARIABLES):
        environ["GOMP_SPINCOUNT"] = DEFAULT_SPINCOUNT
        if environ is os.environ:
            _state["set_in_environment"] = ("GOMP_SPINCOUNT",)
    return {k: environ[k] for k in WAIT_VARIABLES if k in environ}


def environment_without_ours() -> dict[str, str]:
    """This process's environment less what :func:`configure_runtime` set in it: for
    starting other programs (the reference codes) with their own OpenMP defaults."""
    return {k: v for k, v in os.environ.items() if k not in _state["set_in_environment"]}


configure_runtime()  # on import: before any parallel kernel starts the OpenMP runtime


def set_serial(serial: bool) -> None:
    """Run every parallel kernel in its serial variant (True) or threaded (False)."""
    _state["serial"] = bool(serial)


def is_serial() -> bool:
    """Whether kernels currently run their serial variant."""
    return _state["serial"]


def max_threads() -> int:
    """Largest thread count numba can use in this process (NUMBA_NUM_THREADS)."""
    return int(numba.config.NUMBA_NUM_THREADS)


def set_threads(n: int | None) -> int:
    """Set the numba thread count (None or 0: all available). Returns the count in use."""
    top = max_threads()
    if n is None or n <= 0:
        n = top
    if n > top:
        raise ValueError(f"threads = {n}: at most {top} available (NUMBA_NUM_THREADS)")
    numba.set_num_threads(int(n))
    return int(n)


def thread_count() -> int:
    """numba's thread count in this process (what threaded kernels use)."""
    return int(numba.get_num_threads())


def get_threads() -> int:
    """Thread count parallel kernels run with (1 in serial mode)."""
    return 1 if _state["serial"] else int(numba.get_num_threads())


class ParallelKernel:
    """A numba kernel compiled both threaded and serial; calls go to the active one."""

    def __init__(self, fn: Callable):
        self.__doc__ = fn.__doc__
        self.__name__ = fn.__name__
        self.py_func = fn
        self.threaded = numba.njit(parallel=True, cache=True)(fn)
        # A copy under another qualified name, so the two variants do not share
        # numba's on-disk cache index (keyed by qualname and source line).
        twin = types.FunctionType(
            fn.__code__, fn.__globals__, fn.__name__ + "_serial", fn.__defaults__, fn.__closure__
        )
        twin.__qualname__ = fn.__qualname__ + "_serial"
        twin.__module__ = fn.__module__
        self.serial = numba.njit(parallel=False, cache=True)(twin)

    def __call__(self, *args):
        if _state["serial"]:
            return self.serial(*args)
        return self.threaded(*args)


def parallel_kernel(fn: Callable) -> ParallelKernel:
    """Decorator: compile ``fn`` as a cached numba kernel with a serial twin."""
    return ParallelKernel(fn)


def serial_kernel(fn: Callable):
    """Decorator for kernels that are inherently serial (cached njit)."""
    return numba.njit(cache=True)(fn)


# Ranges per balanced loop: divisible by the thread counts 1-6, 8, 10, 12, 15, 16, 20 and 24
# (other counts split them within one range); a constant, since a kernel that asks numba
# for its thread count cannot be cached.
BALANCE_PARTS = 240


# which rows a balanced loop counts as working (balanced_ranges' ``which``)
WORK_SET, WORK_PHASE_NONWALL, WORK_PHASE_WALL = 0, 1, 2


@numba.njit(inline="always", cache=True)
def _works(key, i, which) -> int:
    if which == WORK_SET:
        return 1 if key[i] else 0
    if which == WORK_PHASE_NONWALL:
        return 1 if key[i] >= 0 else 0
    return 1 if key[i] < 0 else 0


@numba.njit(cache=True)
def balanced_ranges(key, n, which):
    """Cut rows [0, n) into :data:`BALANCE_PARTS` consecutive ranges, each holding about
    the same number of working rows: rows with ``key`` set (``which`` = WORK_SET, a bool
    mask), or, with ``key`` the phase, the non-wall rows (WORK_PHASE_NONWALL) or the wall
    rows (WORK_PHASE_WALL). Returns the bounds (BALANCE_PARTS + 1,) int64: range t is rows
    bounds[t] to bounds[t + 1].

    ``prange`` splits its range into equal slices; the wall particles, sorted in
    among the fluid by cell, skip most of the work of a fluid kernel (and the
    fluid that of a wall kernel), so equal slices of rows are not equal work:
    on the 3D dam break the first half of the rows holds 55 % of the fluid. A
    kernel loops ``for t in prange(bounds.size - 1)`` over these ranges instead;
    every row is computed as before, so results are bitwise unchanged. prange
    hands each thread an equal run of consecutive ranges: equal work.
    """
    parts = BALANCE_PARTS
    total = 0
    for i in range(n):
        total += _works(key, i, which)
    bounds = np.full(parts + 1, n, dtype=np.int64)
    bounds[0] = 0
    k = 1
    seen = 0
    for i in range(n):
        if k >= parts:
            break
        seen += _works(key, i, which)
        while k < parts and seen * parts >= k * total:
            bounds[k] = i + 1
            k += 1
    return bounds
