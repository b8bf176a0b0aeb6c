"""Actuation schedules: the force (N) along every spring of a set at time t (s).

Positive forces contract (pull each end toward the other), negative expand.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .scene import Actuation

SCHEDULES = ("linear", "pulses")  # actuation.schedule: see force_at
UNITS = ("force", "strain")  # actuation.unit: N on every spring, or a strain (k r0 times it)


def force_at(act: Actuation, t: float) -> float:
    """The schedule's force (N) at time t (s)."""
    if act.schedule == "linear":
        if not act.times:
            return 0.0
        return float(np.interp(t, act.times, act.forces))
    if t < act.start or act.period <= 0:
        return 0.0
    k = math.floor((t - act.start) / act.period)
    t0 = act.start + k * act.period
    if t0 > act.end:
        return 0.0
    return act.force if t - t0 < act.duration else 0.0


def forces_at(acts: list[Actuation], t: float, out: np.ndarray) -> np.ndarray:
    """Fill ``out`` (len(acts),) with every schedule's force at t."""
    for g, act in enumerate(acts):
        out[g] = force_at(act, t)
    return out
