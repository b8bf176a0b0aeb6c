"""The Python API: build a scene, step it, read the arrays back.

    from telesph import Simulation, scenes
    sim = Simulation(scenes.dam_break(dim=2))
    sim.run(t_end=0.5)
    x, v = sim.particles.x, sim.particles.v      # (n, dim) arrays, SI units
"""

from __future__ import annotations

import time
from dataclasses import MISSING

import numpy as np

from . import bodies, parallel, scenefile, timestep
from .build import build
from .grid import MAX_CELLS, BucketGrid, cells_over
from .particles import PHASE_FLUID, PHASE_WALL
from .scene import Scene, SceneError
from .scenefile import first_difference
from .stages import Stage, plan
from .taps import Emitter

# solver keys a restored state may differ in: they change no particle and no force
STATE_FREE_KEYS = ("t_end", "threads", "serial", "sort_every", "skin", "max_memory")

# Search 5^d cells of side h/2: 42 % fewer candidates than 3^d cells of side h,
# measured 1.7x faster neighbour search on the 50k 3D dam break.
GRID_REACH = 2


class Simulation:
    """A scene's particles, its plan of stages, and the clock."""

    def __init__(self, scene: Scene):
        # the typed copy: plain numbers (numpy scalars and arrays given in code become
        # floats and tuples), every value typed as a scene file's would be; the build checks
        scene = scenefile.typed(scenefile.to_dict(scene, resolve=False))
        self.scene = scene
        self.particles, self.k, self.bodies = build(scene)
        self.emitters = [Emitter(tap, self.k.spacing) for tap in scene.tap]
        self.group_force = np.zeros(len(scene.actuation))  # N (or strain), actuation at t
        self.group_strain = np.array([a.unit == "strain" for a in scene.actuation], np.int8)
        self.collision_loops = 0  # collision passes in the last step
        self.collision_contacts = 0  # contacts left after the last pass of the last step
        if self.bodies is not None:
            P = self.particles
            self.spring_dt = bodies.spring_dt_limits(self.bodies, P["m"], P["phase"], P["pid"])
        else:
            self.spring_dt = (np.inf, np.inf)
        parallel.set_serial(scene.solver.serial)
        self.threads = parallel.set_threads(scene.solver.threads)
        margin = 2.0 * self.k.h
        lo = self.k.box_lo - margin
        hi = self.k.box_hi + margin
        self.skin = float(scene.solver.skin)
        self.list_radius = (1.0 + self.skin) * self.k.h  # m, pairs kept in the lists
        if cells_over(scene.dim, self.list_radius / GRID_REACH, lo, hi) > MAX_CELLS:
            lo = hi = None  # a domain too large to grid: fit the grid to the particles instead
        self.grid = BucketGrid(scene.dim, self.list_radius, lo=lo, hi=hi, reach=GRID_REACH)
        self.builds = 0  # neighbour-list builds so far (memory is sorted every sort_every-th)
        self.list_generation = -1  # particles.generation at the last build; -1: none yet
        self.list_from_state = False  # rebuild the lists of a restored state as they were
        self.rebuilt = False  # the lists were built in this step
        nb = len(scene.body)
        self.body_pressure = (self.bodies.body_pressure if self.bodies is not None
                              else np.zeros(nb + 1, dtype=np.int8))
        self.corr = np.zeros((0, 3))  # collision corrections, grown as needed
        self.active = np.zeros(0, dtype=np.bool_)  # particles that get a neighbour list
        self.near = np.zeros(0, dtype=np.bool_)  # particles near a fluid or body particle
        # wall particles gather their own pressure (walls.pressure = extrapolated)
        self.wall_lists = (scene.walls.model == "particles"
                           and scene.walls.pressure == "extrapolated")
        self.stages: list[Stage] = plan(self)
        self.stage_seconds = {s.name: 0.0 for s in self.stages}  # wall time per stage
        self.t = 0.0
        self.step_count = 0
        self.fixed_dt = float(scene.solver.dt)
        self.dt = self.fixed_dt if self.fixed_dt > 0 else 0.0
        self.v_max = 0.0
        self.a_max = 0.0
        self.warned_dt = False
        self.cfl_dt = np.inf  # s, the CFL estimate of the last step
        self.walls_stalled = 0  # steps in a row the walls put back every moving particle
        self.max_speed = scene.solver.max_speed or self.k.sound_speed  # m/s, divergence bound
        self.nb_start = np.zeros(1, dtype=np.int64)
        self.nb_index = np.zeros(0, dtype=np.int32)

    # -- stepping -------------------------------------------------------
    def step(self) -> float:
        """Advance one time step through every stage of the plan; returns dt (s)."""
        if parallel.is_serial() != self.scene.solver.serial:  # another Simulation changed it
            parallel.set_serial(self.scene.solver.serial)
        clock = time.perf_counter
        for stage in self.stages:
            t0 = clock()
            stage.run(self)
            self.stage_seconds[stage.name] += clock() - t0
        self.t += self.dt
        self.step_count += 1
        return self.dt

    def compute_forces(self) -> None:
        """Run the stages up to and including the external force (paper steps 1-10).

        Leaves density, pressure and acceleration of the current state in the
        arrays without moving anything; for tests and diagnostics.
        """
        for stage in self.stages:
            if max(stage.steps) <= 10:
                stage.run(self)

    def run(self, steps: int | None = None, t_end: float | None = None) -> None:
        """Step ``steps`` times, or until the time reaches ``t_end`` (s).

        Refuses what the command line refuses (SceneError, a ValueError): no
        or both arguments, steps not an integer >= 1, t_end not finite and > 0.
        """
        if steps is None and t_end is None:
            raise ValueError("give steps or t_end")
        scenefile.check_length(steps, t_end)
        done = 0
        while (steps is None or done < steps) and (t_end is None or self.t < t_end - 1e-12):
            self.step()
            done += 1

    # -- checkpoints ------------------------------------------------------
    def get_state(self) -> dict:
        """Everything needed to continue bitwise: live particle arrays and the clock."""
        state = {f"particles/{k}": v for k, v in self.particles.state().items()}
        state["clock"] = np.array([self.t, self.dt], dtype=np.float64)
        state["counters"] = np.array([self.step_count, self.particles._next_pid,
                                      int(self.warned_dt), self.builds,
                                      int(self.skin > 0 and self.list_generation
                                          == self.particles.generation)],
                                     dtype=np.int64)
        state["taps"] = np.array([[e.t_last, e.travelled, e.emitted] for e in self.emitters],
                                 dtype=np.float64).reshape(-1, 3)
        state["scene"] = np.frombuffer(scenefile.dumps(self.scene).encode(), dtype=np.uint8)
        return state

    def set_state(self, state: dict) -> None:
        """Restore a state taken by :meth:`get_state` of the same scene.

        Keys that change neither the particles nor the physics (the end time,
        threads, serial, memory sort, neighbour skin, output) may differ; any
        other difference, or particles that do not match this scene's walls
        and bodies, is refused with a SceneError naming it.
        """
        self._check_state(state)
        P = self.particles
        n = len(state["particles/pid"])
        P.reserve(n)
        P.n = n
        for name in P.arrays:
            if f"particles/{name}" in state or name != "x_list":  # (older checkpoints: none)
                P.arrays[name][:n] = state[f"particles/{name}"]
        P.generation += 1
        self.t, self.dt = (float(v) for v in state["clock"])
        counters = [int(v) for v in state["counters"]]
        step, next_pid, warned = counters[:3]
        self.step_count, P._next_pid, self.warned_dt = step, next_pid, bool(warned)
        self.builds = counters[3] if len(counters) > 3 else step
        # the lists of the saved step were built from x_list in this memory order: build them
        # again from there (same pairs, same order), so that the run continues bitwise
        self.list_from_state = self.skin > 0 and len(counters) > 4 and counters[4] == 1
        for e, (t_last, travelled, emitted) in zip(self.emitters, state["taps"], strict=True):
            e.t_last, e.travelled, e.emitted = float(t_last), float(travelled), int(emitted)

    def _check_state(self, state: dict) -> None:
        """Refuse a state of another scene (see :meth:`set_state`)."""
        if "scene" in state:  # states since the reliability issue carry their scene
            import tomllib

            theirs = tomllib.loads(bytes(state["scene"]).decode())
            ours = scenefile.to_dict(self.scene)
            for d in (theirs, ours):
                d.pop("output", None)
                d.pop("name", None)
                for k in STATE_FREE_KEYS:
                    d.get("solver", {}).pop(k, None)
            if theirs != ours:
                raise SceneError("state", MISSING, "taken from another scene: it differs at "
                                 f"{first_difference(theirs, ours)}")
        P = self.particles
        phase = np.asarray(state["particles/phase"])
        mine = P["phase"]
        for ph, what in [(PHASE_WALL, "wall")] + [(b + 1, f"body {b}")
                                                  for b in range(len(self.scene.body))]:
            if np.count_nonzero(phase == ph) != np.count_nonzero(mine == ph):
                raise SceneError("state", MISSING, f"holds {np.count_nonzero(phase == ph)} "
                                 f"{what} particles, this scene {np.count_nonzero(mine == ph)}")
        if phase.max(initial=0) > len(self.scene.body):
            raise SceneError("state", MISSING, f"holds particles of body {phase.max() - 1}, "
                             f"this scene has {len(self.scene.body)} bodies")
        if not self.scene.tap and np.count_nonzero(phase == PHASE_FLUID) != P.count(PHASE_FLUID):
            raise SceneError("state", MISSING, f"holds {np.count_nonzero(phase == PHASE_FLUID)} "
                             f"fluid particles, this scene (no taps) {P.count(PHASE_FLUID)}")

    # -- time step --------------------------------------------------------
    def dt_limits(self, v_max: float, a_max: float) -> dict[str, float]:
        """The CFL limits (s) for the given max speed and acceleration."""
        lim = timestep.limits(self.k.spacing, self.k.sound_speed, self.k.nu, v_max, a_max,
                              self.scene.solver.cfl)
        if self.bodies is not None:
            lim["spring"], lim["damper"] = self.spring_dt
            lim["dt"] = min(lim["dt"], *self.spring_dt)
        return lim

    def dt_estimate(self) -> float:
        """CFL time step (s) from the current velocities and |g| as the acceleration."""
        v = np.linalg.norm(self.particles.v[self.moving()], axis=1)
        vmax = float(v.max()) if v.size else 0.0
        return self.dt_limits(vmax, float(np.linalg.norm(self.k.gravity)))["dt"]

    # -- reading the state ----------------------------------------------
    def moving(self) -> np.ndarray:
        """Mask (n,) of particles that are integrated (not wall, not pinned)."""
        P = self.particles
        return (P["phase"] != PHASE_WALL) & ~P["pinned"]

    def spring_energy(self) -> float:
        """Elastic energy of all springs, J (0 without bodies)."""
        if self.bodies is None:
            return 0.0
        A, B = self.particles.arrays, self.bodies
        B.map_ids(A["pid"], self.particles.n, self.particles.ids_issued)
        return float(bodies.spring_energy(A["x"], A["phase"], A["pid"], self.particles.n, B.slot,
                                          B.spr_start, B.spr_other, B.spr_r0, B.k))

    def fluid(self) -> np.ndarray:
        """Mask (n,) of fluid particles."""
        return self.particles.mask(PHASE_FLUID)

    def kinetic_energy(self) -> float:
        """Sum of m v^2 / 2 over moving particles, J (J/m in 2D)."""
        P, sel = self.particles, self.moving()
        return float(0.5 * np.sum(P["m"][sel] * np.sum(P.v[sel].astype(float) ** 2, axis=1)))

    def potential_energy(self) -> float:
        """Gravitational energy -sum m g . x over moving particles, J."""
        P, sel = self.particles, self.moving()
        g = self.k.gravity[: self.scene.dim]
        return float(-np.sum(P["m"][sel] * (P.x[sel].astype(float) @ g)))

    def momentum(self) -> np.ndarray:
        """Total linear momentum (dim,) of moving particles, kg m/s."""
        P, sel = self.particles, self.moving()
        return (P["m"][sel, None] * P.v[sel].astype(float)).sum(axis=0)

    def describe_plan(self) -> str:
        """The stage pipeline in the paper's step order, one line per stage."""
        P = self.particles
        head = (f"scene {self.scene.name}: {self.scene.dim}D, "
                f"{P.count(PHASE_FLUID)} fluid + {P.count(PHASE_WALL)} wall particles, "
                f"h = {self.k.h:.4g} m, c = {self.k.sound_speed:.4g} m/s")
        lines = [head]
        for bi, body in enumerate(self.scene.body):
            mask = P["phase"] == bi + 1
            pid = P["pid"][mask]
            per = np.diff(self.bodies.spr_start)[pid]
            lines.append(f"  body {bi} ({body.shape}): {int(mask.sum())} particles, "
                         f"{int(P['pinned'][mask].sum())} pinned, springs per particle "
                         f"{per.mean():.1f} (min {per.min()}, max {per.max()}), "
                         f"L^dens {body.ldens}, body-body pressure "
                         f"{'on' if body.body_pressure else 'off'}")
        lines.append("  steps  stage" + " " * 30 + "particles  why")
        lines += [s.describe() for s in self.stages]
        return "\n".join(lines)
