"""Tiny scenes shared by the tests (kept small: the tests share compiled kernels)."""

import numpy as np
import pytest

from telesph import Domain, FluidBlock, Material, Scene, Solver, Walls


def blob_scene(dim=2, kernel="muller", ratio=1.5, form="consistent", n=8, nu=0.1,
               walls="none", gravity=None, **solver):
    """An n^d block of fluid, spacing 0.1 m, in a box twice its size."""
    l = 0.1
    lo = (0.0,) * dim
    hi = (2 * n * l,) * dim
    block = FluidBlock(lo=(0.5 * n * l,) * dim, hi=(1.5 * n * l,) * dim, spacing=l)
    g = gravity if gravity is not None else (0.0,) * dim
    return Scene(dim=dim, domain=Domain(lo, hi), fluid=[block], gravity=g,
                 walls=Walls(model=walls),
                 material=Material(viscosity=nu, sound_speed=10.0, clamp_negative=False),
                 solver=Solver(kernel=kernel, support_ratio=ratio, pressure_force=form, **solver))


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
