"""The Python API: build a scene, step it, read the arrays back.

    from telesph import Simulation, scenes
    sim = Simulation(scenes.dam_break(dim=2))
    sim.run(t_end=0.5)
    x, v = sim.particles.x, sim.particles.v      # (n, dim) arrays, SI units

A Simulation holds the scene, the :class:`~telesph.context.StepContext` its
stages work on, and the plan of stages; ``step``/``run`` advance it and
``get_state``/``set_state`` save and restore it.
"""

from __future__ import annotations

from dataclasses import MISSING

import numpy as np

from . import bodies, parallel, scenefile
from .build import build
from .clock import Clock
from .context import Scratch, StepContext
from .neighbour_lists import NeighbourLists
from .particles import PHASE_FLUID, PHASE_WALL
from .scene import Scene, SceneError
from .scenefile import first_difference
from .stages import Plan, plan, uses_pair_lists
from .taps import Emitter

# solver keys a restored state may differ in: they change no particle and no force
STATE_FREE_KEYS = ("t_end", "threads", "serial", "sort_every", "skin", "max_memory")


def context(scene: Scene) -> StepContext:
    """Build a typed scene's particles and everything its stages work on."""
    particles, k, body_set = build(scene)
    P = particles
    if body_set is not None:
        spring_dt = bodies.spring_dt_limits(body_set, P["m"], P["phase"], P["pid"])
        body_pressure = body_set.body_pressure
    else:
        spring_dt, body_pressure = None, np.zeros(len(scene.body) + 1, dtype=np.int8)
    solver = scene.solver
    wall_lists = (scene.walls.model == "particles"
                  and scene.walls.effective_pressure() == "extrapolated")
    lists = NeighbourLists(scene.dim, k.h, k.box_lo, k.box_hi, solver.skin, solver.sort_every,
                           wall_lists, pairs=uses_pair_lists(scene))
    clock = Clock(k.spacing, k.sound_speed, k.nu, k.gravity, solver.cfl, solver.dt,
                  solver.max_speed or k.sound_speed, spring_dt)
    scratch = Scratch(group_force=np.zeros(len(scene.actuation)),
                      group_strain=np.array([a.unit == "strain" for a in scene.actuation],
                                            np.int8))
    return StepContext(scene=scene, particles=particles, k=k, bodies=body_set, lists=lists,
                       clock=clock, emitters=[Emitter(tap, k.spacing) for tap in scene.tap],
                       body_pressure=body_pressure, scratch=scratch)


class Simulation:
    """A scene, the context its stages work on, and the plan of stages."""

    def __init__(self, scene: Scene):
        # the typed copy: plain numbers (numpy scalars and arrays given in code become
        # floats and tuples), every value typed as a scene file's would be; the build checks
        self.scene = scenefile.typed(scenefile.to_dict(scene, resolve=False))
        self.ctx = context(self.scene)
        parallel.set_serial(self.scene.solver.serial)
        parallel.set_threads(self.scene.solver.threads)
        self.plan = Plan(plan(self.scene, self.ctx.lists.wall_lists))

    # -- the context's parts, by their usual names ------------------------
    particles = property(lambda self: self.ctx.particles, doc="The particles (Particles).")
    k = property(lambda self: self.ctx.k, doc="The scene's resolved constants (Constants).")
    bodies = property(lambda self: self.ctx.bodies, doc="The spring network (BodySet or None).")
    t = property(lambda self: self.ctx.clock.t, doc="Time, s.")
    dt = property(lambda self: self.ctx.clock.dt, doc="The last step's dt, s.")
    step_count = property(lambda self: self.ctx.clock.step, doc="Steps taken.")
    stages = property(lambda self: self.plan.stages, doc="The stages, in step order.")
    threads = property(lambda self: parallel.thread_count(), doc="numba threads in use.")

    @property
    def stage_seconds(self) -> dict[str, float]:
        """Wall time (s) spent in each stage so far, by stage name."""
        return self.plan.seconds

    @stage_seconds.setter
    def stage_seconds(self, seconds: dict[str, float]) -> None:
        self.plan.seconds = seconds

    # -- stepping -------------------------------------------------------
    def step(self) -> float:
        """Advance one time step through every stage of the plan; returns dt (s)."""
        if parallel.is_serial() != self.scene.solver.serial:  # another Simulation changed it
            parallel.set_serial(self.scene.solver.serial)
        self.plan.run(self.ctx)
        self.ctx.clock.advance()
        return self.ctx.clock.dt

    def compute_forces(self) -> None:
        """Run the stages up to and including the external force (paper steps 1-10).

        Leaves density, pressure and acceleration of the current state in the
        arrays without moving anything; for tests and diagnostics.
        """
        for stage in self.plan.stages:
            if max(stage.steps) <= 10:
                stage.run(self.ctx)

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
        """Everything needed to continue bitwise: live particle arrays, the clock, the
        neighbour lists' bookkeeping and the taps."""
        ctx = self.ctx
        P, clock = ctx.particles, ctx.clock
        state = {f"particles/{k}": v for k, v in P.state().items()}
        state["clock"] = np.array([clock.t, clock.dt], dtype=np.float64)
        state["counters"] = np.array([clock.step, P.ids_issued, int(clock.warned_dt)],
                                     dtype=np.int64)
        state["lists"] = ctx.lists.state(P)
        state["taps"] = np.array([[e.t_last, e.travelled, e.emitted] for e in ctx.emitters],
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
        ctx = self.ctx
        P, clock = ctx.particles, ctx.clock
        n = len(state["particles/pid"])
        P.reserve(n)
        P.n = n
        for name in P.arrays:
            if f"particles/{name}" in state or name != "x_list":  # (older checkpoints: none)
                P.arrays[name][:n] = state[f"particles/{name}"]
        P.generation += 1
        clock.t, clock.dt = (float(v) for v in state["clock"])
        counters = [int(v) for v in state["counters"]]
        clock.step, P._next_pid, clock.warned_dt = counters[0], counters[1], bool(counters[2])
        # older checkpoints: the lists' numbers follow in the counters, or are absent
        builds, kept = (state["lists"] if "lists" in state else
                        counters[3:5] if len(counters) > 4 else (counters[0], 0))
        ctx.lists.restore(int(builds), bool(kept))
        for e, (t_last, travelled, emitted) in zip(ctx.emitters, state["taps"], strict=True):
            e.t_last, e.travelled, e.emitted = float(t_last), float(travelled), int(emitted)

    def _check_state(self, state: dict) -> None:
        """Refuse a state of another scene (see :meth:`set_state`)."""
        if "scene" in state:  # states since the reliability issue carry their scene
            import tomllib

            # typed as a file is: a key added since the state was written takes the value
            # that repeats it (profiles.LEGACY), as its run directory's scene.toml does
            theirs = scenefile.to_dict(scenefile.typed(
                tomllib.loads(bytes(state["scene"]).decode())))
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

    # -- reading the state ----------------------------------------------
    def dt_estimate(self) -> float:
        """CFL time step (s) from the current velocities and |g| as the acceleration."""
        return self.ctx.clock.estimate(self.ctx.particles)

    def moving(self) -> np.ndarray:
        """Mask (n,) of particles that are integrated (not wall, not pinned)."""
        return self.ctx.particles.moving()

    def fluid(self) -> np.ndarray:
        """Mask (n,) of fluid particles."""
        return self.ctx.particles.mask(PHASE_FLUID)

    def spring_energy(self) -> float:
        """Elastic energy of all springs, J (0 without bodies)."""
        B = self.ctx.bodies
        if B is None:
            return 0.0
        P = self.ctx.particles
        A = P.arrays
        B.map_ids(A["pid"], P.n, P.ids_issued)
        return float(bodies.spring_energy(A["x"], A["phase"], A["pid"], P.n, B.slot,
                                          B.spr_start, B.spr_other, B.spr_r0, B.k))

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
        """The stage pipeline in the paper's step order, two lines per stage."""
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
        lines += [s.describe() for s in self.plan.stages]
        return "\n".join(lines)

