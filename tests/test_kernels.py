"""Every kernel integrates as docs/method.md section 2 says, in 2D and 3D."""

import math

import numpy as np
import pytest
from scipy.integrate import quad

from telesph.kernels import evaluate, kernel_constants, lattice_sum

SURFACE = {2: 2.0 * math.pi, 3: 4.0 * math.pi}  # area of the unit sphere in d dimensions
H = 0.7


def radial_integral(f, dim, h=H):
    """Integral of a radial function over the d-ball of radius h."""
    val, _ = quad(lambda r: f(r) * SURFACE[dim] * r ** (dim - 1), 0.0, h, limit=200,
                  epsabs=1e-13, epsrel=1e-12)
    return val


def scalar(kind, kc):
    return lambda r: float(evaluate(kind, np.array([r]), kc)[0])


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("family", ["muller", "cubic_spline", "wendland"])
def test_density_kernel_integrates_to_one(family, dim):
    kc = kernel_constants(family, dim, H)
    assert radial_integral(scalar("density", kc), dim) == pytest.approx(1.0, abs=1e-6)


@pytest.mark.parametrize("dim", [2, 3])
def test_spiky_gradient_is_derivative_of_normalised_spiky(dim):
    kc = kernel_constants("muller", dim, H)
    grad = scalar("gradient", kc)
    # dW/dr = c_g (h - r)^2 is the derivative of W = -c_g/3 (h - r)^3: that W must integrate to 1
    c = -grad(0.0) / H**2 / 3.0
    assert radial_integral(lambda r: c * (H - r) ** 3, dim) == pytest.approx(1.0, abs=1e-6)
    r = np.linspace(0.01, 0.99 * H, 50)
    assert np.allclose(evaluate("gradient", r, kc), -3 * c * (H - r) ** 2, rtol=1e-12)


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("family", ["cubic_spline", "wendland"])
def test_gradient_is_derivative_of_density_kernel(family, dim):
    kc = kernel_constants(family, dim, H)
    r = np.linspace(0.005, 0.995 * H, 200)
    eps = 1e-6
    numeric = (evaluate("density", r + eps, kc) - evaluate("density", r - eps, kc)) / (2 * eps)
    scale = np.abs(evaluate("gradient", r, kc)).max()
    assert np.abs(evaluate("gradient", r, kc) - numeric).max() < 1e-6 * scale


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("family", ["muller", "cubic_spline", "wendland"])
def test_laplacian_kernel_reproduces_laplacian_of_r_squared(family, dim):
    kc = kernel_constants(family, dim, H)
    lap = scalar("laplacian", kc)
    assert radial_integral(lambda r: r * r * lap(r), dim) == pytest.approx(2.0 * dim, rel=1e-6)


@pytest.mark.parametrize("family", ["muller", "cubic_spline", "wendland"])
def test_kernels_vanish_at_and_beyond_support(family):
    for dim in (2, 3):
        kc = kernel_constants(family, dim, H)
        r = np.array([H, 1.01 * H, 3 * H])
        for kind in ("density", "gradient", "laplacian"):
            assert np.all(evaluate(kind, r, kc) == 0.0)


def test_gradient_deficiency_on_lattice_matches_method():
    """docs/method.md 2: sum_j V_j (x_j - x_i) dW/dx on a lattice, spiky at 1.5 l: 0.66 (2D)."""
    l = 1.0
    for dim, family, ratio, expected in [(2, "muller", 1.5, 0.66), (3, "muller", 1.5, 0.68),
                                         (2, "cubic_spline", 2.0, 1.01),
                                         (3, "cubic_spline", 2.0, 1.02)]:
        kc = kernel_constants(family, dim, ratio * l)
        n = 3
        ax = np.arange(-n, n + 1) * l
        pts = np.stack([g.ravel() for g in np.meshgrid(*([ax] * dim), indexing="ij")], axis=1)
        r = np.linalg.norm(pts, axis=1)
        keep = r > 0
        dw = evaluate("gradient", r[keep], kc)
        # x_j - x_i = pts, and grad_i W(|x_i - x_j|) = -dW/dr * pts / r
        s = -np.sum(l**dim * pts[keep, 0] * dw * pts[keep, 0] / r[keep])
        assert s == pytest.approx(expected, abs=0.01), (dim, family, ratio)


def test_lattice_sum_matches_brute_force():
    kc = kernel_constants("muller", 2, 1.5)
    ax = np.arange(-5, 6, dtype=float)
    X, Y = np.meshgrid(ax, ax)
    brute = evaluate("density", np.hypot(X, Y).ravel(), kc).sum()
    assert lattice_sum(kc, 2, 1.0) == pytest.approx(brute, rel=1e-12)


def test_bad_kernel_arguments_are_refused():
    with pytest.raises(ValueError, match="allowed"):
        kernel_constants("gauss", 2, 1.0)
    with pytest.raises(ValueError, match="dim"):
        kernel_constants("muller", 4, 1.0)
    with pytest.raises(ValueError, match="h"):
        kernel_constants("muller", 2, 0.0)


@pytest.mark.parametrize("dim", [2, 3])
def test_cubic_spline_is_the_piecewise_m4_and_the_fused_pair_matches(dim):
    """The branch-free cubic spline equals the textbook piecewise M4 (and its derivative),
    and the force loop's fused (W'/r, Laplacian) equals dw / r and lap_viscosity: bit for
    bit for muller and wendland, to round-off for the spline (Brookshaw's -2 W'/r)."""
    from telesph.kernels import dw_pressure, grad_over_r_and_laplacian, lap_viscosity, w_density

    h = 0.1
    kc = kernel_constants("cubic_spline", dim, h)
    r = np.linspace(1e-4, h, 997)
    q = 2.0 * r / h
    m4 = np.where(q < 1, 1 - 1.5 * q**2 + 0.75 * q**3, np.where(q < 2, 0.25 * (2 - q) ** 3, 0))
    dm4 = np.where(q < 1, -3 * q + 2.25 * q**2, np.where(q < 2, -0.75 * (2 - q) ** 2, 0))
    # q = r (2 / h) in the kernel: an ulp of q, amplified where W -> 0 at the support's edge
    assert np.allclose([w_density(x, kc) for x in r], kc[2] * m4, rtol=1e-13,
                       atol=1e-14 * kc[2])
    assert np.allclose([dw_pressure(x, kc) for x in r], kc[3] * dm4, rtol=1e-12,
                       atol=1e-12 * abs(kc[3]))
    for family in ("muller", "cubic_spline", "wendland"):
        kc = kernel_constants(family, dim, h)
        fused = np.array([grad_over_r_and_laplacian(x, kc) for x in r])
        pair = np.array([(dw_pressure(x, kc) / x, lap_viscosity(x, kc)) for x in r])
        if family == "cubic_spline":
            assert np.allclose(fused, pair, rtol=1e-12, atol=1e-12 * np.abs(pair).max())
        else:
            assert np.array_equal(fused, pair)
