"""Time-step limits (CFL estimates) for explicit weakly compressible SPH.

With l the smallest particle spacing (m), c the sound speed (m/s), nu the
kinematic viscosity (m^2/s) and the current maximum speed and acceleration:

- sound:        dt <= cfl * l / (c + v_max)        (Courant, cfl ~ 0.4)
- viscosity:    dt <= 0.125 l^2 / nu               (Monaghan 1992)
- acceleration: dt <= 0.25 sqrt(l / a_max)         (Monaghan 1992)

Bodies add the springs, 0.5 sqrt(m / sum_q k), and dampers, 0.5 m / sum_q d
(:func:`telesph.bodies.spring_dt_limits`, combined in ``Simulation.dt_limits``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from .parallel import parallel_kernel

VISCOUS_FACTOR = 0.125
ACCELERATION_FACTOR = 0.25


@parallel_kernel
def max_speed_acceleration(v, a, phase, pinned, n):
    """Largest |v| (m/s) and |a| (m/s^2) over moving particles; inf if any is non-finite."""
    v2 = 0.0
    a2 = 0.0
    for i in prange(n):
        if phase[i] < 0 or pinned[i]:
            continue
        vi = v[i, 0] * v[i, 0] + v[i, 1] * v[i, 1] + v[i, 2] * v[i, 2]
        ai = a[i, 0] * a[i, 0] + a[i, 1] * a[i, 1] + a[i, 2] * a[i, 2]
        if not (vi < np.inf and ai < np.inf):  # catches NaN too
            vi = np.inf
        v2 = max(v2, vi)
        a2 = max(a2, ai)
    return math.sqrt(v2), math.sqrt(a2)


def limits(spacing: float, sound_speed: float, viscosity: float, v_max: float, a_max: float,
           cfl: float) -> dict[str, float]:
    """Each time-step limit (s) by name, and their minimum under ``"dt"``."""
    out = {"sound": cfl * spacing / (sound_speed + v_max)}
    out["viscosity"] = VISCOUS_FACTOR * spacing**2 / viscosity if viscosity > 0 else math.inf
    out["acceleration"] = (ACCELERATION_FACTOR * math.sqrt(spacing / a_max)
                           if a_max > 0 else math.inf)
    out["dt"] = min(out.values())
    return out
