"""Turn a :class:`Scene` into particles and the constants the kernels need."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .fluid import DENSITY_MODES, EOS_MODES, PRESSURE_FORMS, density, lattice_mass
from .grid import BucketGrid
from .kernels import kernel_constants
from .particles import PHASE_FLUID, PHASE_WALL, Particles
from .scene import Scene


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
    density_mode: int
    pressure_form: int
    fluid_mass: float  # kg
    box_lo: np.ndarray  # (3,) m
    box_hi: np.ndarray  # (3,) m


def lattice_points(lo, hi, spacing: float) -> np.ndarray:
    """Sites lo + (k + 1/2) spacing inside the box [lo, hi]; (k, dim) m."""
    axes = []
    for a, b in zip(lo, hi, strict=True):
        count = int(math.floor((b - a) / spacing + 1e-9))
        axes.append(a + (np.arange(count) + 0.5) * spacing)
    grids = np.meshgrid(*axes, indexing="ij")
    return np.stack([g.ravel() for g in grids], axis=1)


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
        density_mode=DENSITY_MODES[scene.solver.density],
        pressure_form=PRESSURE_FORMS[scene.solver.pressure_force],
        fluid_mass=mass, box_lo=lo, box_hi=hi,
    )


def wall_layers(scene: Scene) -> int:
    """Wall-particle layers: as given, or enough to cover the kernel support."""
    if scene.walls.layers > 0:
        return scene.walls.layers
    return int(math.ceil(scene.support / scene.spacing - 1e-9))


def add_wall_particles(scene: Scene, k: Constants, particles: Particles) -> None:
    """Static wall particles outside the box faces, with mass rho0 V_b."""
    from .walls import wall_particle_positions

    pts = wall_particle_positions(scene.domain.lo, scene.domain.hi, scene.spacing,
                                  wall_layers(scene), scene.dim)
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


def build(scene: Scene) -> tuple[Particles, Constants]:
    """Check a scene and create its particles: fluid blocks, then wall particles."""
    scene.check()
    k = constants(scene)
    dtype = np.float32 if scene.solver.precision == "float32" else np.float64
    particles = Particles(scene.dim, dtype=dtype)
    rho0 = scene.material.rest_density
    for b in scene.fluid:
        pts = lattice_points(b.lo, b.hi, b.spacing)
        if b.spacing == scene.spacing:
            mass = k.fluid_mass
        else:
            mass = k.fluid_mass * (b.spacing / scene.spacing) ** scene.dim
        particles.add(pts, mass=mass, rest_density=rho0, phase=PHASE_FLUID, v=b.velocity)
    if scene.walls.model == "particles":
        add_wall_particles(scene, k, particles)
    return particles, k
