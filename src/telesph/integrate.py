"""First-order symplectic Euler (paper steps 12 and 13)."""

from __future__ import annotations

from numba import prange

from .parallel import parallel_kernel


@parallel_kernel
def symplectic_euler(x, v, a, phase, pinned, n, dt):
    """v* = v + a dt, then x* = x + v* dt, for every particle that moves (s, m, m/s)."""
    for i in prange(n):
        if phase[i] < 0 or pinned[i]:
            continue
        for ax in range(3):
            v[i, ax] += a[i, ax] * dt
            x[i, ax] += v[i, ax] * dt
