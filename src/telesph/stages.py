"""The step as a plan of stages, in the paper's step order (METHOD.md 4).

Each stage names the paper steps it implements, which particles it touches
(F fluid, T body, W wall) and why the scene needs it. :func:`plan` returns
only the stages a scene needs: no wall stage without box walls, no gravity
stage without gravity, no body stages without bodies.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from . import actuation, bodies, fluid, integrate, taps, timestep, walls
from .grid import max_displacement2
from .particles import PHASE_FLUID, TRANSIENT

if TYPE_CHECKING:
    from .simulation import Simulation


COLLISION_LOOPS = 20  # cap of the collision loop (step 14)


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


@dataclass
class Stage:
    """One stage of the step: ``run(sim)`` reads and writes ``sim.particles``."""

    name: str
    steps: tuple[int, ...]
    touches: str
    why: str
    run: object = field(repr=False)

    def describe(self) -> str:
        """One line for ``telesph plan``: paper steps, name, particles, reason."""
        nums = ",".join(str(s) for s in self.steps) if self.steps else "-"
        return f"{nums:>7}  {self.name:<34} [{self.touches}]  {self.why}"


def _lists_valid(sim: Simulation) -> bool:
    """Whether the neighbour lists of the last build still hold every pair within h: the
    same particles, none moved more than skin h / 2 since (the lists reach (1 + skin) h)."""
    P = sim.particles
    if sim.skin <= 0 or sim.list_generation != P.generation:
        return False
    half_skin = 0.5 * sim.skin * sim.k.h
    return max_displacement2(P.arrays["x"], P.arrays["x_list"], P.n) <= half_skin**2


def _bucket(sim: Simulation) -> None:
    """Step 1, when the lists need a new build: bucket (and every sort_every-th build, sort
    memory by cell) and record the positions the lists are built from."""
    P, g = sim.particles, sim.grid
    sim.rebuilt = False
    if sim.list_from_state:  # a restored state: its lists, from its x_list, no sort
        g.assign(P.arrays["x_list"], P.n)
    elif _lists_valid(sim):
        return
    else:
        order = g.assign(P.arrays["x"], P.n)
        if sim.builds % sim.scene.solver.sort_every == 0:
            P.permute(order, skip=TRANSIENT | {"x_list"})
            g.mark_sorted()
        sim.builds += 1
        if sim.skin > 0:
            P.arrays["x_list"][: P.n] = P.arrays["x"][: P.n]
    sim.rebuilt = True
    sim.list_generation = P.generation


def _neighbours(sim: Simulation) -> None:
    """Step 2: neighbour lists within (1 + skin) h, from the positions of the build."""
    if not sim.rebuilt:
        return
    P = sim.particles
    if sim.active.size < P.n:
        sim.active = np.zeros(P.capacity, dtype=np.bool_)
    # wall particles are sources only: they need no list of their own, except with
    # extrapolated wall pressure, where those that may reach a fluid or body particle gather
    active = np.greater_equal(P.arrays["phase"][: P.n], 0, out=sim.active[: P.n])
    if sim.wall_lists:
        if sim.near.size < P.n:
            sim.near = np.zeros(P.capacity, dtype=np.bool_)
        near = sim.grid.near(active, sim.near[: P.n])
        np.logical_or(active, near, out=active)
    x = P.arrays["x_list"] if sim.skin > 0 else P.arrays["x"]
    sim.nb_start, sim.nb_index = sim.grid.neighbours(x, active)
    sim.list_from_state = False


def _emit(sim: Simulation) -> None:
    P = sim.particles
    rho0 = sim.scene.material.rest_density
    for e in sim.emitters:
        for offset in e.layers_due(sim.t):
            pts = taps.free_sites(e.positions(offset), P.x, 0.5 * sim.k.spacing)
            if len(pts):
                P.add(pts, mass=sim.k.fluid_mass, rest_density=rho0, phase=PHASE_FLUID,
                      v=e.tap.velocity)
                e.emitted += len(pts)


def _slots(sim: Simulation) -> None:
    """Map stable ids to rows after the reordering (springs address particles by id)."""
    P = sim.particles
    sim.bodies.map_ids(P.arrays["pid"], P.n, P.ids_issued)


def _density(sim: Simulation) -> None:
    A, k = sim.particles.arrays, sim.k
    fluid.density(A["x"], A["m"], A["vol"], A["phase"], sim.particles.n, sim.nb_start,
                  sim.nb_index, k.kc, k.density_mode, A["rho"])


def _lens_density(sim: Simulation) -> None:
    A, B = sim.particles.arrays, sim.bodies
    bodies.lens_density(A["x"], A["m"], A["rho0_base"], A["phase"], A["pid"], sim.particles.n,
                        B.slot, B.spr_start, B.spr_other, B.spr_r0, sim.scene.dim, B.lower_f,
                        B.lower_b, B.lower_v, A["ldens"], A["rho0"], A["rho0_bb"], A["vol"])


def _pressure(sim: Simulation) -> None:
    A, k = sim.particles.arrays, sim.k
    fluid.pressure(A["rho"], A["rho0"], A["rho0_bb"], A["phase"], sim.particles.n, k.eos,
                   k.stiffness, k.gamma, k.clamp, A["p"], A["p_bb"])


def _wall_pressure(sim: Simulation) -> None:
    A, k = sim.particles.arrays, sim.k
    fluid.wall_pressure(A["x"], A["rho"], A["p"], A["rho0"], A["phase"], sim.particles.n,
                        sim.nb_start, sim.nb_index, k.kc, _gravity_now(sim), k.eos, k.stiffness,
                        k.gamma, k.clamp, A["rho"], A["p"])


def _forces(sim: Simulation) -> None:
    A, k = sim.particles.arrays, sim.k
    fluid.pressure_viscosity_acceleration(
        A["x"], A["v"], A["m"], A["rho"], A["p"], A["p_bb"], A["phase"], sim.particles.n,
        sim.nb_start, sim.nb_index, k.kc, k.pressure_form, k.mu, sim.scene.walls.viscosity,
        sim.wall_lists, sim.body_pressure, A["a"])


def _springs(sim: Simulation) -> None:
    A, B = sim.particles.arrays, sim.bodies
    actuation.forces_at(sim.scene.actuation, sim.t, sim.group_force)
    dt = sim.dt if sim.dt > 0 else sim.dt_estimate()  # upwind dl uses the previous step's dt
    bodies.spring_forces(A["x"], A["v"], A["m"], A["phase"], A["pid"], sim.particles.n, B.slot,
                         B.spr_start, B.spr_other, B.spr_r0, B.spr_group, sim.group_force,
                         sim.group_strain, B.k, B.d, B.exact_rate, dt, A["a"])


def _collisions(sim: Simulation) -> None:
    """Loop collision passes until none finds a contact, at most COLLISION_LOOPS times."""
    A, B = sim.particles.arrays, sim.bodies
    if sim.corr.shape[0] < sim.particles.n:
        sim.corr = np.zeros((2 * sim.particles.n, 3))
    loops = contacts = 0
    while loops < COLLISION_LOOPS:
        loops += 1
        contacts = bodies.collision_pass(
            A["x"], A["v"], A["m"], A["phase"], A["pinned"], A["pid"], sim.particles.n,
            sim.nb_start, sim.nb_index, B.spr_start, B.spr_other, B.diameter, B.collide, sim.dt,
            sim.corr)
        if contacts == 0:
            break
        bodies.apply_corrections(A["x"], A["v"], sim.particles.n, sim.dt, sim.corr)
    # contacts: those the last pass found (0 when resolved, else the cap was hit)
    sim.collision_loops, sim.collision_contacts = loops, contacts


def _gravity_now(sim: Simulation) -> np.ndarray:
    """Gravity (3,) m/s^2 at the current time, with the ramp."""
    ramp = sim.scene.gravity_ramp
    return sim.k.gravity if ramp <= 0 or sim.t >= ramp else sim.k.gravity * (sim.t / ramp)


def _gravity(sim: Simulation) -> None:
    A = sim.particles.arrays
    fluid.add_gravity(A["a"], A["phase"], A["pinned"], sim.particles.n, _gravity_now(sim))


def _time_step(sim: Simulation) -> None:
    A = sim.particles.arrays
    vmax, amax = timestep.max_speed_acceleration(A["v"], A["a"], A["phase"], A["pinned"],
                                                 sim.particles.n)
    sim.v_max, sim.a_max = vmax, amax
    if not (np.isfinite(vmax) and np.isfinite(amax)) or vmax > sim.max_speed:
        raise _divergence(sim, vmax)
    lim = sim.dt_limits(vmax, amax)
    sim.cfl_dt = lim["dt"]
    if sim.walls_stalled >= STALL_STEPS:
        raise Divergence(sim.step_count, sim.t, f"the walls put back every moving particle in "
                         f"{sim.walls_stalled} steps in a row (fixed dt = {sim.fixed_dt:.3g} s, "
                         f"CFL estimate {lim['dt']:.3g} s): the motion is the walls', not the "
                         "flow's", [], lim["dt"])
    if sim.fixed_dt > 0:
        sim.dt = sim.fixed_dt
        if sim.fixed_dt > lim["dt"] and not sim.warned_dt:
            sim.warned_dt = True
            warnings.warn(
                f"fixed dt = {sim.fixed_dt:.3g} s exceeds the CFL estimate {lim['dt']:.3g} s "
                f"(limited by {min((v, n) for n, v in lim.items() if n != 'dt')[1]}) at step "
                f"{sim.step_count}", stacklevel=2)
    else:
        sim.dt = lim["dt"]


def _divergence(sim: Simulation, vmax: float) -> Divergence:
    """Name the cause and the particles of a failed step (only runs once, at failure)."""
    P = sim.particles
    moving = sim.moving()
    v = np.linalg.norm(P.v.astype(float), axis=1)
    a = np.linalg.norm(P["a"].astype(float), axis=1)
    bad = moving & ~(np.isfinite(v) & np.isfinite(a))
    if bad.any():
        cause = "non-finite velocity or acceleration"
    else:
        bad = moving & (v > sim.max_speed)
        cause = (f"speed {vmax:.4g} m/s passed the bound solver.max_speed = "
                 f"{sim.max_speed:.4g} m/s")
    pids = [int(p) for p in P["pid"][bad][np.argsort(-np.nan_to_num(v[bad], nan=np.inf))]]
    suggested = 0.5 * sim.dt if sim.dt > 0 else np.inf
    estimate = sim.dt_limits(0.0, float(np.linalg.norm(sim.k.gravity)))["dt"]  # CFL at rest
    return Divergence(sim.step_count, sim.t, cause, pids, min(suggested, estimate))


def _integrate(sim: Simulation) -> None:
    A = sim.particles.arrays
    integrate.symplectic_euler(A["x"], A["v"], A["a"], A["phase"], A["pinned"], sim.particles.n,
                               sim.dt)


STALL_STEPS = 3  # steps in a row in which the walls put back every moving particle


def _walls(sim: Simulation) -> None:
    A, k = sim.particles.arrays, sim.k
    hits = walls.clamp_to_box(A["x"], A["v"], A["phase"], A["pinned"], sim.particles.n,
                              k.box_lo, k.box_hi, k.dim, sim.scene.walls.model == "free_slip")
    # a forced dt far above the CFL estimate can carry every particle through a wall each
    # step: the walls then make the motion, and the run would report nonsense as completed
    if sim.fixed_dt > 2.0 * sim.cfl_dt:
        all_hit = hits >= int(np.count_nonzero(sim.moving()))
        sim.walls_stalled = sim.walls_stalled + 1 if all_hit else 0


def _backstop(sim: Simulation) -> None:
    A, k = sim.particles.arrays, sim.k
    half = 0.5 * k.spacing  # the first wall layer lies half a spacing outside each face
    walls.clamp_to_box(A["x"], A["v"], A["phase"], A["pinned"], sim.particles.n,
                       k.box_lo - half, k.box_hi + half, k.dim, True)


def plan(sim: Simulation) -> list[Stage]:
    """The stages this simulation's scene needs, in the paper's step order."""
    scene = sim.scene
    wall_particles = scene.walls.model == "particles"
    has_bodies = bool(scene.body)
    ft = "F,T" if has_bodies else "F"
    ftw = ft + (",W" if wall_particles else "")
    stages = []
    if scene.tap:
        stages.append(Stage(f"emit fluid from {len(scene.tap)} tap(s)", (0,), "F",
                            "[[tap]] given", _emit))
    skin = scene.solver.skin
    when = f"when a particle moved > {skin:g} h / 2" if skin > 0 else "always"
    stages.append(Stage("assign to buckets (sort by cell)", (1,), ftw, when, _bucket))
    if has_bodies:
        stages.append(Stage("map ids to rows (springs)", (1,), "T", "bodies have springs",
                            _slots))
    stages += [
        Stage("find neighbours (5^d cells of h/2)" if skin == 0 else
              f"find neighbours within {1 + skin:g} h (5^d cells)", (2,), ftw, when,
              _neighbours),
        Stage(f"density (3), {scene.solver.density} summation", (3,), ft,
              "wall particles lend mass" if wall_particles else "always", _density),
    ]
    if has_bodies:
        variants = ", ".join(sorted({b.ldens for b in scene.body}))
        stages.append(Stage(f"L^dens (8)-(10), rho0 <- L^dens rho0 [{variants}]", (4, 5), "T",
                            "bodies", _lens_density))
    stages += [
        Stage(f"pressure (4), {scene.material.eos} EOS"
              + (", p >= 0" if scene.material.clamp_negative else ""), (6,), ft, "always",
              _pressure),
    ]
    if sim.wall_lists:
        stages.append(Stage("wall pressure from fluid (Adami)", (6,), "W",
                            "walls.pressure = extrapolated", _wall_pressure))
    stages += [
        Stage(f"pressure force (5, {scene.solver.pressure_force}) + viscosity (6)", (7, 8), ft,
              "nu = 0: viscosity term skipped" if scene.material.viscosity == 0 else "always",
              _forces),
    ]
    if has_bodies:
        extra = f" + {len(scene.actuation)} actuation(s)" if scene.actuation else ""
        stages.append(Stage(f"spring-damper force (7){extra}", (9,), "T", "bodies", _springs))
    if any(g != 0 for g in scene.gravity_vector()):
        ramp = f", ramped over {scene.gravity_ramp:g} s" if scene.gravity_ramp > 0 else ""
        stages.append(Stage(f"gravity{ramp}", (10,), ft, "gravity != 0", _gravity))
    mode = "fixed dt, checked against CFL" if scene.solver.dt > 0 else "adaptive CFL dt"
    stages.append(Stage(f"acceleration -> time step ({mode})", (11,), ft, "always",
                        _time_step))
    stages.append(Stage("symplectic Euler v*, x*", (12, 13), ft, "always", _integrate))
    if any(b.collisions for b in scene.body):
        stages.append(Stage(f"collision loop (at most {COLLISION_LOOPS} passes)", (14,), "T",
                            "bodies with collisions", _collisions))
    if scene.walls.model in ("clamp", "free_slip"):
        stages.append(Stage(f"box walls ({scene.walls.model})", (15,), ft,
                            f"walls.model = {scene.walls.model}", _walls))
    if wall_particles and scene.walls.backstop:
        stages.append(Stage("wall backstop (free-slip at the first wall layer)", (15,), ft,
                            "walls.backstop", _backstop))
    return stages
