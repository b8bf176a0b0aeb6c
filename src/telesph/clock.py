"""The clock of a run (paper step 11): time, the step's dt, and the divergence checks.

The time step is fixed (``solver.dt`` > 0, checked against the CFL estimate
once with a warning) or adaptive: the smallest of the sound, viscosity,
acceleration limits (:mod:`telesph.timestep`) and, with bodies, the spring
and damper limits. A step whose state is non-finite or faster than the
divergence bound raises :class:`Divergence` before it is integrated, so the
positions and velocities are still those of the last good state.
"""

from __future__ import annotations

import warnings

import numpy as np

from . import timestep
from .particles import Particles

STALL_STEPS = 3  # steps in a row in which the walls put back every moving particle


class Divergence(RuntimeError):
    """The state turned non-finite or a particle passed the speed bound.

    Raised before the integration of the failing step, so the particle
    positions and velocities are still those of the last good state.
    """

    def __init__(self, step: int, t: float, cause: str, pids: list[int], suggested_dt: float):
        self.step, self.t, self.cause, self.pids = step, t, cause, pids
        self.suggested_dt = suggested_dt
        shown = ", ".join(str(p) for p in pids[:8]) + (" ..." if len(pids) > 8 else "")
        which = f"; particles (id) {shown}" if pids else ""
        super().__init__(f"diverged at step {step}, t = {t:.6g} s: {cause}{which}; try "
                         f"solver.dt = {suggested_dt:.3g} s or a smaller solver.cfl")


class Clock:
    """Time (s), step count, the step's dt (s) and the limits that choose it."""

    def __init__(self, spacing: float, sound_speed: float, nu: float, gravity: np.ndarray,
                 cfl: float, fixed_dt: float, max_speed: float,
                 spring_dt: tuple[float, float] | None):
        """``spacing`` m, ``sound_speed`` m/s, ``nu`` m^2/s, ``gravity`` (3,) m/s^2,
        ``fixed_dt`` s (0: adaptive), ``max_speed`` m/s (the divergence bound),
        ``spring_dt``: the bodies' (spring, damper) limits in s, or None without bodies."""
        self.spacing, self.sound_speed, self.nu = spacing, sound_speed, nu
        self.g = float(np.linalg.norm(gravity))  # m/s^2, the acceleration of a fluid at rest
        self.cfl = cfl
        self.fixed_dt = float(fixed_dt)
        self.max_speed = max_speed
        self.spring_dt = spring_dt
        self.t = 0.0
        self.step = 0
        self.dt = self.fixed_dt if self.fixed_dt > 0 else 0.0
        self.v_max = 0.0  # m/s, of the last step
        self.a_max = 0.0  # m/s^2, of the last step
        self.cfl_dt = np.inf  # s, the CFL estimate of the last step
        self.warned_dt = False  # the fixed dt above the CFL estimate was reported
        self.walls_stalled = 0  # steps in a row the walls put back every moving particle

    def limits(self, v_max: float, a_max: float) -> dict[str, float]:
        """The CFL limits (s) for the given max speed and acceleration, minimum as "dt"."""
        lim = timestep.limits(self.spacing, self.sound_speed, self.nu, v_max, a_max, self.cfl)
        if self.spring_dt is not None:
            lim["spring"], lim["damper"] = self.spring_dt
            lim["dt"] = min(lim["dt"], *self.spring_dt)
        return lim

    def estimate(self, P: Particles) -> float:
        """CFL time step (s) from the current velocities and |g| as the acceleration."""
        v = np.linalg.norm(P.v[P.moving()], axis=1)
        return self.limits(float(v.max()) if v.size else 0.0, self.g)["dt"]

    def choose_dt(self, P: Particles, v_max: float, a_max: float) -> None:
        """Step 11: the step's dt from this state's max speed and acceleration, or raise
        :class:`Divergence` (non-finite, faster than the bound, walls stalled)."""
        self.v_max, self.a_max = v_max, a_max
        if not (np.isfinite(v_max) and np.isfinite(a_max)) or v_max > self.max_speed:
            raise self.divergence(P, v_max)
        lim = self.limits(v_max, a_max)
        self.cfl_dt = lim["dt"]
        if self.walls_stalled >= STALL_STEPS:
            raise Divergence(self.step, self.t, f"the walls put back every moving particle in "
                             f"{self.walls_stalled} steps in a row (fixed dt = "
                             f"{self.fixed_dt:.3g} s, CFL estimate {lim['dt']:.3g} s): the "
                             "motion is the walls', not the flow's", [], lim["dt"])
        if self.fixed_dt > 0:
            self.dt = self.fixed_dt
            if self.fixed_dt > lim["dt"] and not self.warned_dt:
                self.warned_dt = True
                warnings.warn(
                    f"fixed dt = {self.fixed_dt:.3g} s exceeds the CFL estimate "
                    f"{lim['dt']:.3g} s (limited by "
                    f"{min((v, n) for n, v in lim.items() if n != 'dt')[1]}) at step "
                    f"{self.step}", stacklevel=3)
        else:
            self.dt = lim["dt"]

    def note_walls(self, hits: int, P: Particles) -> None:
        """Count steps in a row in which the box walls put back (``hits``) every moving
        particle of ``P``.

        Only under a forced dt far above the CFL estimate, which can carry every
        particle through a wall each step: the walls then make the motion, and the
        run would report nonsense as completed.
        """
        if self.fixed_dt > 2.0 * self.cfl_dt:
            all_hit = hits >= int(np.count_nonzero(P.moving()))
            self.walls_stalled = self.walls_stalled + 1 if all_hit else 0

    def divergence(self, P: Particles, v_max: float) -> Divergence:
        """Name the cause and the particles of a failed step (only runs once, at failure)."""
        moving = P.moving()
        v = np.linalg.norm(P.v.astype(float), axis=1)
        a = np.linalg.norm(P["a"].astype(float), axis=1)
        bad = moving & ~(np.isfinite(v) & np.isfinite(a))
        if bad.any():
            cause = "non-finite velocity or acceleration"
        else:
            bad = moving & (v > self.max_speed)
            cause = (f"speed {v_max:.4g} m/s passed the bound solver.max_speed = "
                     f"{self.max_speed:.4g} m/s")
        pids = [int(p) for p in P["pid"][bad][np.argsort(-np.nan_to_num(v[bad], nan=np.inf))]]
        suggested = 0.5 * self.dt if self.dt > 0 else np.inf
        at_rest = self.limits(0.0, self.g)["dt"]  # the CFL estimate of a fluid at rest
        return Divergence(self.step, self.t, cause, pids, min(suggested, at_rest))

    def advance(self) -> None:
        """The step is done: t += dt."""
        self.t += self.dt
        self.step += 1
