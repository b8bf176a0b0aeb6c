"""Built-in scenes as Python functions (the TOML files of the scene issue mirror them)."""

from __future__ import annotations

from .scene import Domain, FluidBlock, Material, Scene, Solver, Walls


def dam_break(dim: int = 2, spacing: float = 0.02, width: float = 0.4, tank: float = 1.6,
              walls: str = "clamp", **solver) -> Scene:
    """A water column of ``width`` x 2 ``width`` (x depth ``width`` in 3D) in a tank, m.

    Martin & Moyce's n^2 = 2 column at the left of a tank ``tank`` long and
    2.5 ``width`` tall (and ``width`` deep in 3D).
    """
    lo = (0.0,) * dim
    if dim == 2:
        hi = (tank, 2.5 * width)
        block = FluidBlock(lo=lo, hi=(width, 2 * width), spacing=spacing)
    else:
        hi = (tank, width, 2.5 * width)
        block = FluidBlock(lo=lo, hi=(width, width, 2 * width), spacing=spacing)
    return Scene(dim=dim, domain=Domain(lo, hi), fluid=[block], walls=Walls(model=walls),
                 material=Material(viscosity=1e-4), solver=Solver(**solver),
                 name=f"dam_break_{dim}d")


def hydrostatic(dim: int = 2, spacing: float = 0.05, width: float = 1.0, depth: float = 1.0,
                walls: str = "particles", **solver) -> Scene:
    """A column ``depth`` deep filling a tank ``width`` wide (and deep in 3D), m."""
    lo = (0.0,) * dim
    top = 1.5 * depth
    hi = (width, top) if dim == 2 else (width, width, top)
    bhi = (width, depth) if dim == 2 else (width, width, depth)
    return Scene(dim=dim, domain=Domain(lo, hi), fluid=[FluidBlock(lo, bhi, spacing)],
                 walls=Walls(model=walls), material=Material(viscosity=0.05),
                 solver=Solver(**solver), name=f"hydrostatic_{dim}d")
