"""Built-in scenes as parametrised Python builders.

The shipped ``dam_break_*`` and ``hydrostatic_*`` files in ``scenes_data/``
are these builders at their shipped resolution; a test keeps the two
identical. The paper scenes exist only as files.
"""

from __future__ import annotations

from .scene import Domain, FluidBlock, Material, Output, Scene, Solver, Walls


def _walls(model: str | None) -> Walls:
    """The schema's walls, with ``model`` when given."""
    return Walls() if model is None else Walls(model=model)


def dam_break(dim: int = 2, spacing: float = 0.02, width: float = 0.4, tank: float = 1.6,
              walls: str | None = None, **solver) -> Scene:
    """Martin & Moyce's n^2 = 2 column, ``width`` x 2 ``width`` (x ``width`` deep in 3D), m.

    The column stands at the left of a tank ``tank`` long and 2.5 ``width``
    tall (and ``width`` deep in 3D). ``walls``: ``walls.model`` (default the
    schema's); ``solver`` keys go to :class:`Solver`.
    """
    lo = (0.0,) * dim
    if dim == 2:
        hi = (tank, 2.5 * width)
        block = FluidBlock(lo=lo, hi=(width, 2 * width), spacing=spacing)
    else:
        hi = (tank, width, 2.5 * width)
        block = FluidBlock(lo=lo, hi=(width, width, 2 * width), spacing=spacing)
    solver.setdefault("t_end", 1.0 if dim == 2 else 0.5)
    return Scene(dim=dim, domain=Domain(lo, hi), fluid=[block], walls=_walls(walls),
                 material=Material(viscosity=1e-4), solver=Solver(**solver),
                 name=f"dam_break_{dim}d")


def hydrostatic(dim: int = 2, spacing: float = 0.05, width: float = 1.0, depth: float = 1.0,
                walls: str | None = None, viscosity: float = 0.05, **solver) -> Scene:
    """A column ``depth`` deep filling a tank ``width`` wide (and deep in 3D), m."""
    lo = (0.0,) * dim
    top = 1.5 * depth
    hi = (width, top) if dim == 2 else (width, width, top)
    bhi = (width, depth) if dim == 2 else (width, width, depth)
    solver.setdefault("t_end", 2.0 if dim == 2 else 1.0)
    return Scene(dim=dim, domain=Domain(lo, hi), fluid=[FluidBlock(lo, bhi, spacing)],
                 walls=_walls(walls), material=Material(viscosity=viscosity),
                 solver=Solver(**solver), output=Output(frame_interval=0.05),
                 name=f"hydrostatic_{dim}d")
