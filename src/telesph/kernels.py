"""SPH smoothing kernels in 2D and 3D, as inlined numba functions.

Two families, selected per scene:

- ``muller`` (Müller et al. 2003, the paper's): poly6 for density, the spiky
  gradient for pressure, the viscosity-kernel Laplacian for viscosity.
- ``cubic_spline`` (Monaghan's M4 spline with smoothing length h/2): the
  spline for density, its gradient for pressure, and Brookshaw's Laplacian
  L = -2 W'(r) / r for viscosity.
- ``wendland`` (Wendland's C2 function, q = r / h): W = c (1 - q)^4 (1 + 4 q)
  for density, its gradient and Brookshaw's Laplacian; free of the pairing
  instability (Dehnen & Aly 2012). On the hydrostatic column it did not
  lower the pressure scatter (8.7-9.6 % against the spline's 11.9 % at
  h = 2-3 l, 5 cm spacing).

``h`` is always the support radius (the paper's r_e): every kernel is zero for
r >= h. A kernel is described by a float64 array ``kc`` of length 5,
``[family, h, c_w, c_g, c_l]``, built once by :func:`kernel_constants`, so the
numba loops take one argument and compile one signature. Units: W in 1/m^d,
dW/dr in 1/m^(d+1), the Laplacian kernel in 1/m^(d+2).
"""

from __future__ import annotations

import math

import numba
import numpy as np

# kc[0]: the family; the kernels below branch on these names (numba freezes them)
MULLER = 0
CUBIC_SPLINE = 1
WENDLAND = 2
FAMILIES = {"muller": MULLER, "cubic_spline": CUBIC_SPLINE, "wendland": WENDLAND}
KC_SIZE = 6  # the length of kernel_constants' array (a dummy's too: numba checks no bounds)


def kernel_constants(family: str, dim: int, h: float) -> np.ndarray:
    """Normalisation constants of a kernel family for support radius ``h`` (m).

    Returns ``kc``, float64 array of shape (6,): family id, h, the constants
    of the density, gradient and Laplacian kernels, and the scale of q (q = r kc[5]:
    2 / h for the cubic spline, 1 / h for Wendland's; a multiplication in the pair
    loops instead of a division).
    """
    if family not in FAMILIES:
        raise ValueError(f"kernel {family!r}: allowed {sorted(FAMILIES)}")
    if dim not in (2, 3):
        raise ValueError(f"dim = {dim}: allowed 2 or 3")
    if not h > 0:
        raise ValueError(f"support radius h = {h}: must be > 0")
    if FAMILIES[family] == MULLER:
        if dim == 3:
            cw = 315.0 / (64 * math.pi * h**9)
            cg, cl = -45.0 / (math.pi * h**6), 45.0 / (math.pi * h**6)
        else:
            cw, cg, cl = 4.0 / (math.pi * h**8), -30.0 / (math.pi * h**5), 40.0 / (math.pi * h**5)
    elif FAMILIES[family] == WENDLAND:
        cw = 21.0 / (2.0 * math.pi * h**3) if dim == 3 else 7.0 / (math.pi * h**2)
        cg, cl = -20.0 * cw / h, 40.0 * cw / (h * h)
    else:
        s = 0.5 * h
        sigma = 1.0 / math.pi if dim == 3 else 10.0 / (7.0 * math.pi)
        cw, cg, cl = sigma / s**dim, sigma / s ** (dim + 1), -2.0 * sigma / s ** (dim + 2)
    scale = 2.0 / h if FAMILIES[family] == CUBIC_SPLINE else 1.0 / h
    kc = np.array([float(FAMILIES[family]), h, cw, cg, cl, scale], dtype=np.float64)
    assert kc.size == KC_SIZE
    return kc


@numba.njit(inline="always", cache=True)
def w_density(r, kc):
    """Density kernel W(r) (poly6 or spline), 1/m^d."""
    h = kc[1]
    if r >= h:
        return 0.0
    if kc[0] == MULLER:
        d = h * h - r * r
        return kc[2] * d * d * d
    if kc[0] == WENDLAND:
        q = r * kc[5]
        t = 1.0 - q
        return kc[2] * t * t * t * t * (1.0 + 4.0 * q)
    # cubic spline, branch-free (a pair's q is as likely below 1 as above): with
    # t1 = max(1 - q, 0), t2 = 2 - q, W = (t2^3 / 4 - t1^3), W' = (3 t1^2 - 3 t2^2 / 4) / s
    q = r * kc[5]
    t1 = max(1.0 - q, 0.0)
    t2 = 2.0 - q
    return kc[2] * (0.25 * t2 * t2 * t2 - t1 * t1 * t1)


@numba.njit(inline="always", cache=True)
def dw_pressure(r, kc):
    """Radial derivative dW/dr of the pressure kernel (spiky or spline), <= 0."""
    h = kc[1]
    if r >= h:
        return 0.0
    if kc[0] == MULLER:
        d = h - r
        return kc[3] * d * d
    if kc[0] == WENDLAND:
        q = r * kc[5]
        t = 1.0 - q
        return kc[3] * q * t * t * t
    q = r * kc[5]
    t1 = max(1.0 - q, 0.0)
    t2 = 2.0 - q
    return kc[3] * (3.0 * t1 * t1 - 0.75 * t2 * t2)


@numba.njit(inline="always", cache=True)
def lap_viscosity(r, kc):
    """Laplacian kernel for viscosity (Müller's, or Brookshaw's -2 W'/r), >= 0."""
    h = kc[1]
    if r >= h:
        return 0.0
    if kc[0] == MULLER:
        return kc[4] * (h - r)
    if kc[0] == WENDLAND:
        t = 1.0 - r * kc[5]
        return kc[4] * t * t * t
    q = r * kc[5]
    if q < 1.0:
        return kc[4] * (-3.0 + 2.25 * q)
    t = 2.0 - q
    return -kc[4] * 0.75 * t * t / q


@numba.njit(inline="always", cache=True)
def grad_over_r_and_laplacian(r, kc):
    """(W'(r) / r, viscosity Laplacian) of the pressure and viscosity kernels, for r > 0.

    The pair :func:`dw_pressure` / r and :func:`lap_viscosity`, with the cubic
    spline's shared work done once (its Laplacian is Brookshaw's -2 W'/r, as
    kc[4] = -2 kc[3] / s; equal to :func:`lap_viscosity` to round-off); bit
    for bit the pair for the other families.
    """
    if kc[0] == CUBIC_SPLINE:
        g = dw_pressure(r, kc) / r
        return g, -2.0 * g
    return dw_pressure(r, kc) / r, lap_viscosity(r, kc)


@numba.njit(cache=True)
def _evaluate(r, kc, which):
    out = np.empty(r.size)
    for i in range(r.size):
        if which == 0:
            out[i] = w_density(r[i], kc)
        elif which == 1:
            out[i] = dw_pressure(r[i], kc)
        else:
            out[i] = lap_viscosity(r[i], kc)
    return out


def evaluate(kind: str, r: np.ndarray, kc: np.ndarray) -> np.ndarray:
    """Evaluate one kernel (``"density"``, ``"gradient"`` or ``"laplacian"``) at radii r (m)."""
    which = {"density": 0, "gradient": 1, "laplacian": 2}[kind]
    return _evaluate(np.ascontiguousarray(r, dtype=np.float64).ravel(), kc, which)


def lattice_sum(kc: np.ndarray, dim: int, spacing: float) -> float:
    """Sum of the density kernel over an infinite square/cubic lattice, self included.

    ``spacing**dim / lattice_sum`` is the volume per particle that makes the
    lattice sit exactly at its rest density (1/m^d).
    """
    h = kc[1]
    n = int(math.ceil(h / spacing)) + 1
    ax = np.arange(-n, n + 1) * spacing
    grids = np.meshgrid(*([ax] * dim), indexing="ij")
    r = np.sqrt(sum(g**2 for g in grids)).ravel()
    return float(evaluate("density", r, kc).sum())
