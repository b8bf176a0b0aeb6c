"""The step as a plan of stages, in the paper's step order (docs/method.md 4).

Each stage names the paper steps it implements, which particles it touches
(F fluid, T body, W wall), why the scene needs it, and what it reads and
writes: particle fields by name (``x``, ``rho``, ...; ``*`` for every field,
as when memory is reordered or particles are added) and parts of the
:class:`~telesph.context.StepContext` (``lists``, ``bodies``, ``clock.t``,
``clock.dt``, ``clock``, ``taps``, ``scratch``). A stage's ``run`` takes the
context only. :func:`plan` returns only the stages a scene needs: no wall
stage without box walls, no gravity stage without gravity, no body stages
without bodies.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from . import actuation, bodies, fluid, integrate, taps, timestep, walls
from .context import StepContext
from .particles import PHASE_FLUID
from .scene import Scene

COLLISION_LOOPS = 20  # cap of the collision loop (step 14)


@dataclass
class Stage:
    """One stage of the step: ``run(ctx)`` reads ``reads`` and writes ``writes`` only."""

    name: str
    steps: tuple[int, ...]
    touches: str
    why: str
    run: object = field(repr=False)
    reads: tuple[str, ...] = ()
    writes: tuple[str, ...] = ()

    def describe(self) -> str:
        """Two lines for ``telesph plan``: paper steps, name, particles, reason; then
        what it reads and writes."""
        nums = ",".join(str(s) for s in self.steps) if self.steps else "-"
        return (f"{nums:>7}  {self.name:<34} [{self.touches}]  {self.why}\n"
                f"{'':>9}reads {', '.join(self.reads)}; writes {', '.join(self.writes)}")


class Plan:
    """The stages of a scene's step, in order, and the wall time spent in each."""

    def __init__(self, stages: list[Stage]):
        self.stages = stages
        self.seconds = {s.name: 0.0 for s in stages}  # s, wall time per stage

    def run(self, ctx: StepContext) -> None:
        """One pass through every stage."""
        clock = time.perf_counter
        for stage in self.stages:
            t0 = clock()
            stage.run(ctx)
            self.seconds[stage.name] += clock() - t0


def _emit(ctx: StepContext) -> None:
    P, k = ctx.particles, ctx.k
    rho0 = ctx.scene.material.rest_density
    for e in ctx.emitters:
        for offset in e.layers_due(ctx.clock.t):
            pts = taps.free_sites(e.positions(offset), P.x, 0.5 * k.spacing)
            if len(pts):
                P.add(pts, mass=k.fluid_mass, rest_density=rho0, phase=PHASE_FLUID,
                      v=e.tap.velocity)
                e.emitted += len(pts)


def _bucket(ctx: StepContext) -> None:
    ctx.lists.bucket(ctx.particles)


def _neighbours(ctx: StepContext) -> None:
    ctx.lists.find(ctx.particles)


def _neighbours_density(ctx: StepContext) -> None:
    ctx.lists.find(ctx.particles, density=(ctx.k.density_mode, ctx.k.kc))


def _slots(ctx: StepContext) -> None:
    """Map stable ids to rows after the reordering (springs address particles by id)."""
    P = ctx.particles
    ctx.bodies.map_ids(P.arrays["pid"], P.n, P.ids_issued)


def _density(ctx: StepContext) -> None:
    A, k, L = ctx.particles.arrays, ctx.k, ctx.lists
    fluid.density(A["x"], A["m"], A["vol"], A["phase"], ctx.particles.n, L.start, L.index,
                  k.kc, k.density_mode, A["rho"])


def _lens_density(ctx: StepContext) -> None:
    A, B = ctx.particles.arrays, ctx.bodies
    bodies.lens_density(A["x"], A["m"], A["rho0_base"], A["phase"], A["pid"], ctx.particles.n,
                        B.slot, B.spr_start, B.spr_other, B.spr_r0, ctx.scene.dim, B.lower_f,
                        B.lower_b, B.lower_v, A["ldens"], A["rho0"], A["rho0_bb"], A["vol"])


def _pressure(ctx: StepContext) -> None:
    A, k = ctx.particles.arrays, ctx.k
    fluid.pressure(A["rho"], A["rho0"], A["rho0_bb"], A["phase"], ctx.particles.n, k.eos,
                   k.stiffness, k.gamma, k.clamp, A["p"], A["p_bb"])


def _wall_pressure(ctx: StepContext) -> None:
    A, k, L = ctx.particles.arrays, ctx.k, ctx.lists
    fluid.wall_pressure(A["x"], A["rho"], A["p"], A["rho0"], A["phase"], ctx.particles.n,
                        L.wall_start, L.wall_index, k.kc, ctx.gravity_now(), k.eos, k.stiffness,
                        k.gamma, k.clamp, A["rho"], A["p"])


def _forces(ctx: StepContext) -> None:
    A, k, L, S = ctx.particles.arrays, ctx.k, ctx.lists, ctx.scratch
    if S.q.shape != A["p"].shape or S.q.dtype != A["p"].dtype:
        S.q, S.q_bb, S.inv_rho = (np.empty_like(A["p"]) for _ in range(3))
    if L.pairs is not None:
        fluid.pair_acceleration(
            A["x"], A["v"], A["m"], A["rho"], A["p"], A["p_bb"], A["phase"], ctx.particles.n,
            L.pairs.order, L.pairs.chunks, L.pairs.rows, L.pairs.cap, L.pairs.owns,
            L.pairs.totals, k.kc, k.pressure_form, k.mu, k.av, ctx.scene.walls.viscosity,
            L.wall_lists, ctx.body_pressure, S.q, S.q_bb, S.inv_rho, A["a"])
        return
    fluid.pressure_viscosity_acceleration(
        A["x"], A["v"], A["m"], A["rho"], A["p"], A["p_bb"], A["phase"], ctx.particles.n,
        L.start, L.index, k.kc, k.pressure_form, k.mu, k.av, ctx.scene.walls.viscosity,
        L.wall_lists, ctx.body_pressure, S.q, S.q_bb, A["a"])


def _springs(ctx: StepContext) -> None:
    P, B, S, clock = ctx.particles, ctx.bodies, ctx.scratch, ctx.clock
    A = P.arrays
    actuation.forces_at(ctx.scene.actuation, clock.t, S.group_force)
    dt = clock.dt if clock.dt > 0 else clock.estimate(P)  # upwind dl uses the last step's dt
    bodies.spring_forces(A["x"], A["v"], A["m"], A["phase"], A["pid"], P.n, B.slot,
                         B.spr_start, B.spr_other, B.spr_r0, B.spr_group, S.group_force,
                         S.group_strain, B.k, B.d, B.exact_rate, dt, A["a"])


def _collisions(ctx: StepContext) -> None:
    """Loop collision passes until none finds a contact, at most COLLISION_LOOPS times."""
    P, B, S, L, dt = ctx.particles, ctx.bodies, ctx.scratch, ctx.lists, ctx.clock.dt
    A = P.arrays
    if S.corr.shape[0] < P.n:
        S.corr = np.zeros((2 * P.n, 3))
    loops = contacts = 0
    while loops < COLLISION_LOOPS:
        loops += 1
        contacts = bodies.collision_pass(
            A["x"], A["v"], A["m"], A["phase"], A["pinned"], A["pid"], P.n, L.start, L.index,
            B.spr_start, B.spr_other, B.diameter, B.collide, dt, S.corr)
        if contacts == 0:
            break
        bodies.apply_corrections(A["x"], A["v"], P.n, dt, S.corr)
    # contacts: those the last pass found (0 when resolved, else the cap was hit)
    S.collision_loops, S.collision_contacts = loops, contacts


def _gravity(ctx: StepContext) -> None:
    A = ctx.particles.arrays
    fluid.add_gravity(A["a"], A["phase"], A["pinned"], ctx.particles.n, ctx.gravity_now())


def _time_step(ctx: StepContext) -> None:
    P = ctx.particles
    A = P.arrays
    vmax, amax = timestep.max_speed_acceleration(A["v"], A["a"], A["phase"], A["pinned"], P.n)
    ctx.clock.choose_dt(P, vmax, amax)


def _integrate(ctx: StepContext) -> None:
    A = ctx.particles.arrays
    integrate.symplectic_euler(A["x"], A["v"], A["a"], A["phase"], A["pinned"],
                               ctx.particles.n, ctx.clock.dt)


def _walls(ctx: StepContext) -> None:
    P, k = ctx.particles, ctx.k
    A = P.arrays
    hits = walls.clamp_to_box(A["x"], A["v"], A["phase"], A["pinned"], P.n, k.box_lo,
                              k.box_hi, k.dim, ctx.scene.walls.model == "free_slip")
    ctx.clock.note_walls(hits, P)


def _backstop(ctx: StepContext) -> None:
    A, k = ctx.particles.arrays, ctx.k
    half = 0.5 * k.spacing  # the first wall layer lies half a spacing outside each face
    walls.clamp_to_box(A["x"], A["v"], A["phase"], A["pinned"], ctx.particles.n,
                       k.box_lo - half, k.box_hi + half, k.dim, True)


def uses_pair_lists(scene: Scene) -> bool:
    """Whether a scene's neighbour lists hold each pair once (:mod:`telesph.pair_scan`):
    where no stage reads per-particle rows (the body stages do) and the lists are built
    at every step (a skin's lists also serve a separate density pass)."""
    return not scene.body and scene.solver.skin == 0


def plan(scene: Scene, wall_lists: bool) -> list[Stage]:
    """The stages a scene needs, in the paper's step order; ``wall_lists``: wall particles
    gather their own pressure (walls.pressure = extrapolated)."""
    wall_particles = scene.walls.model == "particles"
    has_bodies = bool(scene.body)
    ft = "F,T" if has_bodies else "F"
    ftw = ft + (",W" if wall_particles else "")
    stages = []
    if scene.tap:
        stages.append(Stage(f"emit fluid from {len(scene.tap)} tap(s)", (0,), "F",
                            "[[tap]] given", _emit, ("x", "clock.t", "taps"), ("*", "taps")))
    skin = scene.solver.skin
    when = f"when a particle moved > {skin:g} h / 2" if skin > 0 else "always"
    stages.append(Stage("assign to buckets (sort by cell)", (1,), ftw, when, _bucket,
                        ("x", "x_list", "lists"), ("*", "x_list", "lists")))
    if has_bodies:
        stages.append(Stage("map ids to rows (springs)", (1,), "T", "bodies have springs",
                            _slots, ("pid", "bodies"), ("bodies",)))
    density = f"density (3), {scene.solver.density} summation"
    lend = "wall particles lend mass" if wall_particles else "always"
    if skin == 0:  # the lists are built every step: sum the density in the same scan
        found = "each pair once" if uses_pair_lists(scene) else "neighbours"
        stages.append(Stage(f"find {found} (5^d cells of h/2) + {density}", (2, 3), ftw,
                            f"always; {lend}", _neighbours_density,
                            ("x", "m", "vol", "phase", "lists"), ("lists", "rho")))
    else:
        stages += [
            Stage(f"find neighbours within {1 + skin:g} h (5^d cells)", (2,), ftw, when,
                  _neighbours, ("x", "x_list", "phase", "lists"), ("lists",)),
            Stage(density, (3,), ft, lend, _density, ("x", "m", "vol", "phase", "lists"),
                  ("rho",)),
        ]
    if has_bodies:
        variants = ", ".join(sorted({b.ldens for b in scene.body}))
        stages.append(Stage(f"L^dens (8)-(10), rho0 <- L^dens rho0 [{variants}]", (4, 5), "T",
                            "bodies", _lens_density,
                            ("x", "m", "rho0_base", "phase", "pid", "bodies"),
                            ("ldens", "rho0", "rho0_bb", "vol")))
    stages.append(Stage(f"pressure (4), {scene.material.eos} EOS"
                        + (", p >= 0" if scene.material.clamp_negative else ""), (6,), ft,
                        "always", _pressure, ("rho", "rho0", "rho0_bb", "phase"), ("p", "p_bb")))
    if wall_lists:
        stages.append(Stage("wall pressure from fluid (Adami)", (6,), "W",
                            "walls.pressure = extrapolated", _wall_pressure,
                            ("x", "rho", "p", "rho0", "phase", "lists", "clock.t"), ("rho", "p")))
    stages.append(Stage(f"pressure force (5, {scene.solver.pressure_force}) + viscosity (6)",
                        (7, 8), ft, "nu = 0: viscosity term skipped"
                        if scene.material.viscosity == 0 else "always", _forces,
                        ("x", "v", "m", "rho", "p", "p_bb", "phase", "lists"), ("a", "scratch")))
    if has_bodies:
        extra = f" + {len(scene.actuation)} actuation(s)" if scene.actuation else ""
        stages.append(Stage(f"spring-damper force (7){extra}", (9,), "T", "bodies", _springs,
                            ("x", "v", "a", "m", "phase", "pid", "pinned", "bodies", "clock.t",
                             "clock.dt"), ("a", "scratch")))
    if any(g != 0 for g in scene.gravity_vector()):
        ramp = f", ramped over {scene.gravity_ramp:g} s" if scene.gravity_ramp > 0 else ""
        stages.append(Stage(f"gravity{ramp}", (10,), ft, "gravity != 0", _gravity,
                            ("a", "phase", "pinned", "clock.t"), ("a",)))
    mode = "fixed dt, checked against CFL" if scene.solver.dt > 0 else "adaptive CFL dt"
    stages.append(Stage(f"acceleration -> time step ({mode})", (11,), ft, "always",
                        _time_step, ("v", "a", "phase", "pinned", "pid", "clock"), ("clock",)))
    stages.append(Stage("symplectic Euler v*, x*", (12, 13), ft, "always", _integrate,
                        ("x", "v", "a", "phase", "pinned", "clock.dt"), ("x", "v")))
    if any(b.collisions for b in scene.body):
        stages.append(Stage(f"collision loop (at most {COLLISION_LOOPS} passes)", (14,), "T",
                            "bodies with collisions", _collisions,
                            ("x", "v", "m", "phase", "pinned", "pid", "lists", "bodies",
                             "clock.dt"), ("x", "v", "scratch")))
    if scene.walls.model in ("clamp", "free_slip"):
        stages.append(Stage(f"box walls ({scene.walls.model})", (15,), ft,
                            f"walls.model = {scene.walls.model}", _walls,
                            ("x", "v", "phase", "pinned", "clock"), ("x", "v", "clock")))
    if wall_particles and scene.walls.backstop:
        stages.append(Stage("wall backstop (free-slip at the first wall layer)", (15,), ft,
                            "walls.backstop", _backstop, ("x", "v", "phase", "pinned"),
                            ("x", "v")))
    return stages
