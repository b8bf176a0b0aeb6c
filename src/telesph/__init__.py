"""telesph: SPH fluids coupled with telescopic mass-spring bodies (Hirato & Kawaguchi 2009)."""

from . import numba_cache  # noqa: F401  (first: sets numba's cache folder before any kernel)
from .clock import Divergence
from .parallel import get_threads, set_serial, set_threads
from .particles import PHASE_FLUID, PHASE_WALL, Particles
from .scene import Domain, FluidBlock, Material, Scene, SceneError, Solver, Walls
from .simulation import Simulation
from .sweep import expand_grid, read_table, run_sweep

__version__ = "0.1.0"

__all__ = [
    "Divergence", "Domain", "FluidBlock", "Material", "PHASE_FLUID", "PHASE_WALL", "Particles",
    "Scene", "SceneError", "Simulation", "Solver", "Walls", "get_threads", "set_serial",
    "set_threads", "expand_grid", "read_table", "run_sweep", "__version__",
]
