"""Tiny scenes shared by the tests (kept small: the tests share compiled kernels)."""

import os
import subprocess
import sys
from pathlib import Path

# Under pytest-xdist (the README's commands run two workers, -n 2) each worker has a core of
# its own, so each runs numba on one thread, and so do the studies it starts as
# subprocesses: two threads per worker on 2 cores made the quick loop 1.5x slower (148 s
# against 99 s in one side-by-side run). The checks of the threaded kernels against the
# serial ones start their own process on every thread (every_thread_env).
_THREADS_GIVEN = os.environ.get("NUMBA_NUM_THREADS")
if os.environ.get("PYTEST_XDIST_WORKER"):
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from telesph import Domain, FluidBlock, Material, Scene, Solver, Walls  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent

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


def every_thread_env() -> dict[str, str]:
    """The environment for a subprocess that must run numba's threaded kernels on as many
    threads as the suite was started with (every core unless NUMBA_NUM_THREADS was set),
    not the one thread of an xdist worker."""
    env = {k: v for k, v in os.environ.items()  # not a worker: no conftest sets 1 again
           if k not in ("NUMBA_NUM_THREADS", "PYTEST_XDIST_WORKER")}
    if _THREADS_GIVEN is not None:
        env["NUMBA_NUM_THREADS"] = _THREADS_GIVEN
    return env


# The longest tests (their modules' share of a whole run, most first), collected first: with
# two xdist workers the long ones then run side by side instead of one worker finishing them
# alone at the end. Measured with --durations (NUMBA_NUM_THREADS=1, beside 2 busy processes).
LONGEST = ("test_body_models.py::test_quick_study", "test_validation.py::test_validation_quick",
           "test_reliability.py::test_bounds_checked_pass", "test_benchmarks_tradeoff.py::",
           "test_benchmarks.py::test_throughput_quick", "test_shipped_scenes.py::",
           "test_defaults.py::test_quick_study", "test_benchmarks.py::")


def pytest_configure(config):
    # One paper figure's tests share its quick run (a module fixture, 1-4 min): they carry
    # an xdist_group mark, and "loadgroup" keeps a group on one worker ("load", xdist's
    # default for -n, made each figure once per worker: fig5's setup ran twice, 267 and
    # 261 s). Unless --dist is given, the controller schedules by group and each worker
    # (which parses the command line again, so sees no --dist) labels its tests by group.
    if any(a.startswith("--dist") for a in config.invocation_params.args):
        return
    if os.environ.get("PYTEST_XDIST_WORKER"):
        config.option.loadgroup = True
    elif getattr(config.option, "dist", "no") == "load":
        config.option.dist = "loadgroup"


def pytest_collection_modifyitems(config, items):
    def rank(item) -> int:
        return next((i for i, key in enumerate(LONGEST) if key in item.nodeid), len(LONGEST))

    items.sort(key=rank)  # stable: the rest keep pytest's order


QUICK_CASES = ("damped_spring", "hydrostatic", "archimedes", "penetration")


@pytest.fixture(scope="session")
def quick_validation(tmp_path_factory):
    """``(out, completed process)`` of one ``python -m validation CASES --quick`` run, shared
    by the tests that read it: the validation test, and the body-model study, which measures
    the run directories of its default model's scenes there instead of running them again
    (``--runs-from``). Both carry the mark ``xdist_group("validation_quick")``, so one
    worker runs it once."""
    out = tmp_path_factory.mktemp("validation_quick")
    r = subprocess.run([sys.executable, "-m", "validation", *QUICK_CASES, "--quick", "--out",
                        str(out)], cwd=ROOT, capture_output=True, text=True, timeout=900)
    return out, r


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
