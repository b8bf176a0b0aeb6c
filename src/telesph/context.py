"""What a stage of the step receives: the :class:`StepContext`.

A stage reads and writes only the context: the particles (structure of
arrays), the scene's resolved constants, the bodies' spring network, the
neighbour lists, the clock, the taps, and scratch arrays kept between steps
so that no step allocates. Each stage declares which of these it reads and
writes (:class:`telesph.stages.Stage`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .bodies import BodySet
from .build import Constants
from .clock import Clock
from .neighbour_lists import NeighbourLists
from .particles import Particles
from .scene import Scene
from .taps import Emitter


@dataclass
class Scratch:
    """Per-step working values that outlive a stage: actuation, collision counts, and
    the pressure force's per-particle terms."""

    group_force: np.ndarray  # (actuations,) N (or strain), each actuation at t
    group_strain: np.ndarray  # (actuations,) int8: 1 where the actuation is a strain
    corr: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # collision corrections
    q: np.ndarray = field(default_factory=lambda: np.zeros(0))  # p / rho^2 (pressure force)
    q_bb: np.ndarray = field(default_factory=lambda: np.zeros(0))  # p_bb / rho^2
    inv_rho: np.ndarray = field(default_factory=lambda: np.zeros(0))  # 1 / rho (pair lists)
    collision_loops: int = 0  # collision passes in the last step
    collision_contacts: int = 0  # contacts left after the last pass of the last step


@dataclass
class StepContext:
    """Everything the stages of a step read and write."""

    scene: Scene
    particles: Particles
    k: Constants
    bodies: BodySet | None
    lists: NeighbourLists
    clock: Clock
    emitters: list[Emitter]
    body_pressure: np.ndarray  # (bodies + 1,) int8: body-body pressure per phase
    scratch: Scratch

    def gravity_now(self) -> np.ndarray:
        """Gravity (3,) m/s^2 at the current time, with the ramp."""
        ramp, t = self.scene.gravity_ramp, self.clock.t
        return self.k.gravity if ramp <= 0 or t >= ramp else self.k.gravity * (t / ramp)
