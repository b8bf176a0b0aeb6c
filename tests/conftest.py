"""Tiny scenes shared by the tests (kept small: the tests share compiled kernels)."""

import os

# Under pytest-xdist (the quick loop: python -m pytest -m "not slow" -n 2) each worker has a
# core of its own, so each runs numba on one thread: two threads per worker on 2 cores made
# the loop 1.5x slower (148 s against 99 s in one side-by-side run). The full suite runs in
# one process with every thread, so the threaded kernels are tested there.
if os.environ.get("PYTEST_XDIST_WORKER"):
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import pytest

from telesph import Domain, FluidBlock, Material, Scene, Solver, Walls

# A tiny 2D scene file: a 0.2 x 0.4 m column (50 particles) in a 0.8 x 0.6 m box, without
# fluid keys (what a profile fills: tests/test_profiles.py).
TINY_BARE = """
name = "tiny"
dim = 2
[domain]
lo = [0.0, 0.0]
hi = [0.8, 0.6]
[[fluid]]
lo = [0.0, 0.0]
hi = [0.2, 0.4]
spacing = 0.04
[solver]
t_end = 0.05
"""
# The same column with the fluid keys of the defaults before the defaults study (clamp
# walls, poly6 / spiky at 1.5 l, linear EOS, mass summation, no artificial viscosity): the
# run machinery's tests (divergence at a forced dt, walls that stop the motion, resumes)
# were written for them.
TINY = (TINY_BARE
        .replace("[[fluid]]", '[walls]\nmodel = "clamp"\n[material]\neos = "linear"\n'
                 'artificial_viscosity = 0.0\n[[fluid]]')
        .replace("[solver]\n", '[solver]\nkernel = "muller"\nsupport_ratio = 1.5\n'
                 'density = "mass"\n'))

# A small box body to append to TINY (mass summation, so not the default L^dens variant,
# which needs volume summation).
BODY = """
[[body]]
shape = "box"
spacing = 0.02
lo = [0.4, 0.1]
hi = [0.5, 0.2]
ldens = "body_fluid"
"""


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
