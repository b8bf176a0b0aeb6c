"""Turn a :class:`Scene` into particles and the constants the kernels need."""

from __future__ import annotations

from dataclasses import MISSING, dataclass

import numpy as np

from . import bodies, shapes
from .bodies import BodySet
from .fluid import DENSITY_MODES, EOS_MODES, PRESSURE_FORMS, density, lattice_mass
from .grid import BucketGrid
from .kernels import kernel_constants, lattice_sum
from .particles import PHASE_FLUID, PHASE_WALL, PRECISIONS, Particles
from .scene import Body, Scene, SceneError
from .scenefile import check


@dataclass
class Constants:
    """Resolved numbers of a scene, in the form the kernels take them."""

    dim: int
    h: float  # support radius, m
    spacing: float  # fluid spacing l, m
    kc: np.ndarray  # kernel constants (kernels.kernel_constants)
    gravity: np.ndarray  # (3,) m/s^2
    sound_speed: float  # m/s
    stiffness: float  # c^2, m^2/s^2 (k_press of the linear EOS)
    gamma: float
    eos: int
    clamp: bool
    mu: float  # dynamic viscosity nu rho0, Pa s
    nu: float  # kinematic viscosity, m^2/s
    av: float  # artificial viscosity alpha c h, m^2/s (0: none)
    density_mode: int
    pressure_form: int
    fluid_mass: float  # kg
    box_lo: np.ndarray  # (3,) m
    box_hi: np.ndarray  # (3,) m


def constants(scene: Scene) -> Constants:
    """Resolve the kernel, EOS and gravity constants of a checked scene."""
    d = scene.dim
    h = scene.support
    kc = kernel_constants(scene.solver.kernel, d, h)
    mat = scene.material
    if mat.mass == "lattice":
        mass = lattice_mass(mat.rest_density, scene.spacing, d, kc)
    else:
        mass = mat.rest_density * scene.spacing**d
    g = np.zeros(3)
    g[:d] = scene.gravity_vector()
    lo = np.zeros(3)
    hi = np.zeros(3)
    lo[:d] = scene.domain.lo
    hi[:d] = scene.domain.hi
    c = scene.sound_speed()
    return Constants(
        dim=d, h=h, spacing=scene.spacing, kc=kc, gravity=g, sound_speed=c,
        stiffness=c * c, gamma=mat.gamma, eos=EOS_MODES[mat.eos], clamp=mat.clamp_negative,
        mu=mat.viscosity * mat.rest_density, nu=mat.viscosity,
        av=mat.artificial_viscosity * c * h,
        density_mode=DENSITY_MODES[scene.solver.density],
        pressure_form=PRESSURE_FORMS[scene.solver.pressure_force],
        fluid_mass=mass, box_lo=lo, box_hi=hi,
    )


def add_wall_particles(scene: Scene, k: Constants, particles: Particles) -> None:
    """Static wall particles outside the box faces, with mass rho0 V_b."""
    pts = shapes.wall_particle_positions(scene.domain.lo, scene.domain.hi, scene.spacing,
                                         shapes.wall_layers(scene), scene.dim)
    rho0 = scene.material.rest_density
    s = particles.add(pts, mass=k.fluid_mass, rest_density=rho0, phase=PHASE_WALL)
    if scene.walls.volume == "akinci":
        # V_b = 1 / sum_k W_bk over wall particles (Akinci et al. 2012), mass rho0 V_b.
        x = np.zeros((pts.shape[0], 3), dtype=np.float64)
        x[:, : scene.dim] = pts
        ones = np.ones(pts.shape[0])
        phase = np.zeros(pts.shape[0], dtype=np.int32)
        rho = np.zeros(pts.shape[0])
        grid = BucketGrid(scene.dim, k.h)
        order = grid.assign(x, pts.shape[0])
        x = np.ascontiguousarray(x[order])
        grid.assign(x, pts.shape[0])
        nb_start, nb_index = grid.neighbours(x)
        density(x, ones, ones, phase, pts.shape[0], nb_start, nb_index, k.kc, 0, rho)
        inv = np.empty_like(rho)
        inv[order] = 1.0 / rho
        particles.arrays["m"][s] = rho0 * inv
        particles.arrays["vol"][s] = inv


def body_mass(scene: Scene, k: Constants, body: Body) -> tuple[float, float]:
    """Particle mass (kg) and base rest density (kg/m^3) of a body (docs/method.md 7.1).

    ``material.mass = "spacing"``: m = s rho0 l_b^d, rest density s rho0 (the
    natural reading). ``"lattice"``: m = s m_f (l_b / l)^d, so that body and
    fluid have the mass density ratio s whatever the kernel's lattice sums,
    and the rest density is what the body's own lattice sums to.
    """
    s, d = body.specific_gravity, scene.dim
    if scene.material.mass == "spacing":
        return s * scene.material.rest_density * body.spacing**d, s * scene.material.rest_density
    m = s * k.fluid_mass * (body.spacing / scene.spacing) ** d
    return m, m * lattice_sum(k.kc, d, body.spacing)


def add_bodies(scene: Scene, k: Constants, particles: Particles,
               positions: list[np.ndarray]) -> BodySet | None:
    """Create every body's particles and the spring network (built once, cKDTree)."""
    if not scene.body:
        return None
    nb = len(scene.body)
    pairs, r0s, groups = [], [], []
    per_phase = {name: np.zeros(nb + 1, dtype=np.int8) for name in
                 ("exact_rate", "lower_f", "lower_b", "lower_v", "body_pressure", "collide")}
    kk, dd, diam = np.zeros(nb + 1), np.zeros(nb + 1), np.zeros(nb + 1)
    for bi, (body, x) in enumerate(zip(scene.body, positions, strict=True)):
        phase = bi + 1
        mass, rho0 = body_mass(scene, k, body)
        s = particles.add(x, mass=mass, rest_density=rho0, phase=phase, v=body.velocity,
                          pinned=shapes.body_pinned(body, x))
        first = int(particles.arrays["pid"][s.start])
        local = bodies.spring_pairs(x, bodies.spring_radius_of(scene, body))
        r0 = np.linalg.norm(x[local[:, 1]] - x[local[:, 0]], axis=1)
        group = np.full(len(local), -1, dtype=np.int64)
        for g, act in enumerate(scene.actuation):
            if act.body != bi:
                continue
            chosen = np.ones(len(local), bool)
            inside = np.ones(len(x), bool)
            if act.region_lo is not None:
                inside &= np.all((x >= act.region_lo) & (x <= act.region_hi), axis=1)
            if act.radial:
                r = np.linalg.norm(x - np.asarray(body.center), axis=1)
                inside &= (r >= act.radial[0]) & (r <= act.radial[1])
            chosen = inside[local[:, 0]] & inside[local[:, 1]]
            if not chosen.any():
                raise SceneError(f"actuation[{g}]", MISSING, "selects no spring of body "
                                 f"{bi}: widen region_lo/region_hi or radial")
            if np.any(group[chosen] >= 0):
                other = int(group[chosen][group[chosen] >= 0][0])
                raise SceneError(f"actuation[{g}]", MISSING, f"selects springs already driven "
                                 f"by actuation[{other}]: make the regions disjoint")
            group[chosen] = g
        pairs.append(local + first)
        r0s.append(r0)
        groups.append(group)
        kk[phase], dd[phase], diam[phase] = body.k, body.d, body.spacing
        f, b, v = bodies.LDENS_EFFECT[body.ldens]
        per_phase["lower_f"][phase], per_phase["lower_b"][phase] = f, b
        per_phase["lower_v"][phase] = v
        per_phase["exact_rate"][phase] = body.damper == bodies.DAMPER_RATES[1]
        per_phase["body_pressure"][phase] = body.body_pressure
        per_phase["collide"][phase] = body.collisions
    npid = particles._next_pid
    start, other, r0, group = bodies.csr_from_pairs(
        np.concatenate(pairs), np.concatenate(r0s), np.concatenate(groups), npid)
    return BodySet(count=nb, spr_start=start, spr_other=other, spr_r0=r0, spr_group=group,
                   k=kk, d=dd, diameter=diam, slot=np.zeros(0, dtype=np.int64), **per_phase)


def carve_fluid(scene: Scene, particles: Particles) -> None:
    """Remove fluid particles closer than (l + l_b)/2 + gap l to a body particle."""
    from scipy.spatial import cKDTree

    P = particles
    fluid = np.flatnonzero(P["phase"] == PHASE_FLUID)
    if not len(fluid):
        return
    drop = np.zeros(P.n, bool)
    tree = cKDTree(P.x[fluid])
    for bi, body in enumerate(scene.body):
        reach = 0.5 * (scene.spacing + body.spacing) + body.gap * scene.spacing
        xb = P.x[P["phase"] == bi + 1]
        for hits in tree.query_ball_point(xb, reach - 1e-9 * reach):
            drop[fluid[hits]] = True
    if drop.any():
        P.keep(np.flatnonzero(~drop))


def build(scene: Scene) -> tuple[Particles, Constants, BodySet | None]:
    """Check a typed scene (:func:`scenefile.check`, once per scene) and create its
    particles: fluid blocks, bodies, then wall particles."""
    geometry = check(scene)
    k = constants(scene)
    dtype = PRECISIONS[scene.solver.precision]
    particles = Particles(scene.dim, dtype=dtype)
    rho0 = scene.material.rest_density
    for b, pts in zip(scene.fluid, geometry.fluid, strict=True):
        if b.spacing == scene.spacing:
            mass = k.fluid_mass
        else:
            mass = k.fluid_mass * (b.spacing / scene.spacing) ** scene.dim
        particles.add(pts, mass=mass, rest_density=rho0, phase=PHASE_FLUID, v=b.velocity)
    body_set = add_bodies(scene, k, particles, geometry.body)
    if body_set is not None:
        carve_fluid(scene, particles)
    if scene.walls.model == "particles":
        add_wall_particles(scene, k, particles)
    return particles, k, body_set
