"""Walls of the axis-aligned domain box (paper 3.1.2, step 15) and wall particles.

Three models:

- ``clamp`` (the paper's): a particle that went through a wall is put back on
  it and its whole velocity is set to zero (no-slip).
- ``free_slip``: put back on the wall, only the velocity's normal component
  is zeroed (and only when it points out of the box).
- ``particles``: layers of static wall particles on the fluid lattice outside
  every face of the box (Akinci et al. 2012 style): they contribute
  rho0 V_b to the density sum and push back through the pressure force; no
  position correction. ``volume = "lattice"`` gives each the volume of a
  fluid lattice site (right for several layers); ``"akinci"`` uses
  V_b = 1 / sum_k W_bk over the wall particles (right for one layer).
  ``pressure = "mirror"``: in the pressure force each wall particle takes the
  pressure and density of the particle it acts on (Akinci et al. 2012);
  ``"extrapolated"``: each gets its own, extrapolated from its fluid
  neighbours with the hydrostatic term (Adami et al. 2012,
  :func:`telesph.fluid.wall_pressure`). ``backstop``: :func:`clamp_to_box`
  free-slip on the plane of the first wall layer, half a spacing outside
  each face, for particles the pressure did not stop.
"""

from __future__ import annotations

from numba import prange

from .parallel import parallel_kernel

WALL_MODELS = ("clamp", "free_slip", "particles", "none")
WALL_PRESSURES = ("auto", "mirror", "extrapolated")  # auto: extrapolated with wall particles
WALL_VOLUMES = ("lattice", "akinci")  # walls.volume: see build.add_wall_particles


@parallel_kernel
def clamp_to_box(x, v, phase, pinned, n, lo, hi, dim, slip):
    """Step 15: push particles back into [lo, hi]; zero v (slip=False) or its normal part.

    Returns the number of particles put back.
    """
    hits = 0
    for i in prange(n):
        if phase[i] < 0 or pinned[i]:
            continue
        hit = False
        for ax in range(dim):
            if x[i, ax] < lo[ax]:
                x[i, ax] = lo[ax]
                hit = True
                if slip and v[i, ax] < 0.0:
                    v[i, ax] = 0.0
            elif x[i, ax] > hi[ax]:
                x[i, ax] = hi[ax]
                hit = True
                if slip and v[i, ax] > 0.0:
                    v[i, ax] = 0.0
        if hit:
            hits += 1
            if not slip:
                v[i, 0] = 0.0
                v[i, 1] = 0.0
                v[i, 2] = 0.0
    return hits
