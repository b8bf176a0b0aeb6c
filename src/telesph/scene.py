"""A scene: everything a run needs, as dataclasses (SI units), and its validation.

Build one in code (``Scene(dim=2, domain=Domain(...), fluid=[FluidBlock(...)])``)
or load it from TOML (:mod:`telesph.scenefile`). Every field carries its
default, unit and allowed values in its metadata; :func:`validate` checks a
raw dict against them (the same path serves files, ``--set`` overrides and
scenes built in code) and ``docs/scenes.md`` is generated from them.
"""

from __future__ import annotations

import math
from dataclasses import MISSING, dataclass, field

from .actuation import SCHEDULES, UNITS
from .bodies import DAMPER_RATES, LDENS_EFFECT, SPRING_RADIUS_OF
from .fluid import DENSITY_MODES, EOS_MODES, MASS_RULES, PRESSURE_FORMS
from .kernels import FAMILIES
from .output import FRAME_FIELDS
from .particles import PRECISIONS
from .shapes import BODY_SHAPES, PIN_MODES
from .walls import WALL_MODELS, WALL_PRESSURES, WALL_VOLUMES


class SceneError(ValueError):
    """A scene value the solver cannot use; names the file, key path and what is allowed."""

    def __init__(self, key: str, value, allowed: str, source: str | None = None):
        self.key, self.value, self.allowed, self.source = key, value, allowed, source
        super().__init__(self._text())

    def _text(self) -> str:
        where = f"{self.source}: " if self.source else ""
        val = "" if self.value is MISSING else f" = {self.value!r}"
        return f"{where}{self.key}{val}: {self.allowed}"

    def at(self, source: str | None) -> SceneError:
        """The same error, naming the file it came from."""
        if source and not self.source:
            self.source = source
            self.args = (self._text(),)
        return self


def key(default=MISSING, unit: str = "", doc: str = "", choices=None, lo=None, lo_open=False,
        hi=None, vector=False, factory=None):
    """A scene field with its documentation and allowed values.

    ``lo``/``hi`` bound numbers (``lo_open``: strictly above lo); ``choices``
    lists allowed strings; ``vector``: a list of ``dim`` finite numbers.
    """
    md = {"unit": unit, "doc": doc, "choices": choices, "lo": lo, "lo_open": lo_open, "hi": hi,
          "vector": vector}
    if factory is not None:
        return field(default_factory=factory, metadata=md)
    return field(default=default, metadata=md)


@dataclass
class Domain:
    """The simulation box [lo, hi]; walls, if any, lie on its faces."""

    lo: tuple[float, ...] = key(unit="m", doc="lower corner", vector=True)
    hi: tuple[float, ...] = key(unit="m", doc="upper corner (every component > lo)",
                                vector=True)


@dataclass
class Walls:
    """Wall model on the faces of the domain box."""

    model: str = key("particles", doc="clamp: the paper's (back onto the wall, v = 0); free_slip: "
                     "back onto the wall, normal v = 0; particles: boundary particles; none",
                     choices=WALL_MODELS)
    layers: int = key(0, doc="wall-particle layers; 0: enough to cover the kernel support",
                      lo=0, hi=8)
    volume: str = key("lattice", doc="wall-particle volume: lattice (the fluid lattice site's) "
                      "or akinci (1 / sum of W over wall particles)", choices=WALL_VOLUMES)
    viscosity: bool = key(True, doc="wall particles enter the viscosity sum at rest (no-slip)")
    pressure: str = key("auto", doc="wall-particle pressure in the pressure force: mirror (the "
                        "pressure and density of the particle it acts on, Akinci et al. 2012), "
                        "extrapolated (its own, from its fluid neighbours plus the hydrostatic "
                        "term, Adami et al. 2012; walls.model = particles only) or auto "
                        "(extrapolated with wall particles; the other models have none). A "
                        "resolved scene file writes what auto chose", choices=WALL_PRESSURES)
    backstop: bool = key(True, doc="particles only: a fluid or body particle that passes the "
                         "first layer of wall particles is put back on it with its outward "
                         "normal velocity removed (the pressure alone lets fast or isolated "
                         "particles through the layers); false: the pure boundary-particle model")

    def effective_pressure(self) -> str:
        """``pressure`` with ``auto`` resolved: extrapolated for wall particles, else mirror
        (no wall particles: nothing acts)."""
        if self.pressure != "auto":
            return self.pressure
        return "extrapolated" if self.model == "particles" else "mirror"


@dataclass
class Material:
    """The fluid's material and equation of state."""

    rest_density: float = key(1000.0, "kg/m^3", "rest density rho0 (1e-3 to 1e6: far outside, "
                              "p / rho^2 in the pressure force leaves the floating-point range)",
                              lo=1e-3, hi=1e6)
    viscosity: float = key(0.0, "m^2/s", "kinematic viscosity nu (mu = nu rho0)", lo=0.0)
    sound_speed: float = key(0.0, "m/s", "sound speed c (k_press = c^2); 0: 10 sqrt(2 |g| H), H "
                             "the tallest block, or 10 x the fastest block speed", lo=0.0)
    eos: str = key("tait", doc="linear: p = c^2 (rho - rho0), the paper's (4); tait: "
                   "p = rho0 c^2 / gamma ((rho/rho0)^gamma - 1)", choices=tuple(EOS_MODES))
    gamma: float = key(7.0, doc="Tait exponent", lo=1.0)
    clamp_negative: bool = key(True, doc="clamp negative pressure to 0")
    mass: str = key("lattice", doc="particle mass: lattice (the initial lattice sums to rho0) "
                    "or spacing (rho0 l^d)", choices=MASS_RULES)
    artificial_viscosity: float = key(0.5, doc="Monaghan's artificial viscosity alpha: "
                                      "Pi_ij = -alpha c h (v_ij . r_ij) / ((r^2 + 0.01 h^2) "
                                      "rho_ij) on approaching pairs, with h the support "
                                      "radius (Monaghan 1992), wall particles included at rest; "
                                      "0: none (the paper's)", lo=0.0, hi=1.0)


@dataclass
class FluidBlock:
    """A box [lo, hi] filled with fluid particles on a lattice of ``spacing``."""

    lo: tuple[float, ...] = key(unit="m", doc="lower corner", vector=True)
    hi: tuple[float, ...] = key(unit="m", doc="upper corner", vector=True)
    spacing: float = key(unit="m", doc="lattice spacing l; the smallest sets h", lo=0.0,
                         lo_open=True)
    velocity: tuple[float, ...] | None = key(None, "m/s", "initial velocity (default at rest)",
                                             vector=True)


@dataclass
class Solver:
    """Discretisation and time stepping."""

    kernel: str = key("cubic_spline", doc="muller: poly6 / spiky / viscosity Laplacian (the "
                      "paper's); cubic_spline; wendland (C2)", choices=tuple(FAMILIES))
    support_ratio: float = key(2.0, doc="support radius h / fluid spacing l (the paper: 1.5)",
                               lo=1.0, hi=4.0)
    pressure_force: str = key("consistent", doc="consistent: Monaghan's symmetric form; paper: "
                              "(5), half the pressure gradient", choices=tuple(PRESSURE_FORMS))
    density: str = key("volume", doc="mass: summation (3); volume: rho0_i sum_j V0_j W_ij",
                       choices=tuple(DENSITY_MODES))
    dt: float = key(0.0, "s", "fixed time step; 0: adaptive from the CFL estimate", lo=0.0)
    cfl: float = key(0.4, doc="Courant factor of the sound-speed limit", lo=0.0, lo_open=True,
                     hi=1.0)
    force_dt: bool = key(False, doc="accept a fixed dt above twice the CFL estimate")
    t_end: float = key(1.0, "s", "end time", lo=0.0, lo_open=True)
    max_speed: float = key(0.0, "m/s", "a faster particle stops the run as diverged; 0: the "
                           "sound speed", lo=0.0)
    precision: str = key("float64", doc="floating-point precision", choices=tuple(PRECISIONS))
    threads: int = key(0, doc="numba threads; 0: all cores", lo=0)
    serial: bool = key(False, doc="run the serial variant of every kernel")
    sort_every: int = key(5, doc="reorder particles in memory by cell at every N-th build of "
                          "the neighbour lists", lo=1)
    skin: float = key(0.0, doc="neighbour-list skin as a fraction of h: lists hold pairs "
                      "within (1 + skin) h and are rebuilt only when a particle has moved more "
                      "than skin h / 2 since the last build (exact: no pair within h is "
                      "missed); 0: rebuilt every step", lo=0.0, hi=1.0)
    spacing: float = key(0.0, "m", "the fluid spacing l that sets h = support_ratio l; 0: the "
                         "smallest [[fluid]] block's (required without blocks)", lo=0.0)
    max_memory: float = key(0.0, "GiB", "refuse a scene whose estimated memory is above this; "
                            "0: 80 % of this machine's memory (raise it to allow more)",
                            lo=0.0)


@dataclass
class Body:
    """A telescopic body: particles at their own spacing joined by springs with dampers."""

    shape: str = key(doc="box [lo, hi]; sphere (solid); shell (sphere, `layers` thick); cap "
                     "(shell within `cap_angle` of the upward pole); sheet (horizontal, `size`, "
                     "`layers` thick); points (from `file`)", choices=BODY_SHAPES)
    spacing: float = key(unit="m", doc="body particle spacing l_b (the paper: half the fluid's)",
                         lo=0.0, lo_open=True)
    lo: tuple[float, ...] | None = key(None, "m", "box: lower corner", vector=True)
    hi: tuple[float, ...] | None = key(None, "m", "box: upper corner", vector=True)
    center: tuple[float, ...] | None = key(None, "m", "sphere, shell, cap, sheet: centre",
                                           vector=True)
    radius: float = key(0.0, "m", "sphere, shell, cap: outer radius", lo=0.0)
    size: tuple[float, ...] | None = key(None, "m", "sheet: extent along each axis (the last "
                                         "component is ignored: `layers` sets the thickness)",
                                         vector=True)
    layers: int = key(1, doc="shell, cap, sheet: particle layers", lo=1, hi=16)
    cap_angle: float = key(90.0, "deg", "cap: half-angle from the upward pole", lo=0.0,
                           lo_open=True, hi=180.0)
    file: str = key("", doc="points: a mesh file meshio reads; its points are the particles")
    specific_gravity: float = key(1.0, doc="s: the body's density over the fluid's rho0; "
                                  "its particles' mass and base rest density follow "
                                  "material.mass (docs/method.md 7.1) "
                                  "(at most 1000: a body particle's mass enters the fluid's "
                                  "pressure sum, and far above the fluid's it makes the fluid's "
                                  "step vanish)", lo=0.0, lo_open=True, hi=1000.0)
    k: float = key(30.0, "N/m", "spring coefficient", lo=0.0)
    d: float = key(10.0, "N s/m", "damper coefficient", lo=0.0)
    h_spr: float = key(2.1, doc="connection radius over l_b (or over l: `h_spr_of`)", lo=1.0,
                       lo_open=True, hi=10.0)
    h_spr_of: str = key("body", doc="what h_spr is a ratio of: body (l_b) or fluid (l) spacing",
                        choices=SPRING_RADIUS_OF)
    damper: str = key("upwind", doc="length change: upwind (the paper's predicted length) or "
                      "exact ((v_q - v_i) . r_hat)", choices=DAMPER_RATES)
    ldens: str = key("rest_volume_hybrid", doc="where the stretch-lowered threshold acts: "
                     "rest_volume_hybrid (the body-model study's best, docs/body_models.md: "
                     "where compressed, L^dens > 1, the rest volume of a body particle / "
                     "L^dens in every density sum; where stretched the volume kept and the "
                     "threshold alone lowered by L^dens (toward bodies too, which matters "
                     "only with body_pressure); needs solver.density = volume), "
                     "rest_volume (the rest volume / L^dens everywhere and the threshold "
                     "lowered; needs solver.density = volume), body_fluid "
                     "(the threshold lowered in body-fluid "
                     "pairs only), literal (in all pairs; needs body_pressure), off (the "
                     "conventional mass-spring model)", choices=tuple(LDENS_EFFECT))
    body_pressure: bool = key(False, doc="SPH pressure between body particles")
    collisions: bool = key(True, doc="body particles not joined by a spring collide")
    pin: str = key("none", doc="pinned particles: none, rim (sheet, cap), region (pin_lo, "
                   "pin_hi)", choices=PIN_MODES)
    pin_lo: tuple[float, ...] | None = key(None, "m", "pin = region: lower corner", vector=True)
    pin_hi: tuple[float, ...] | None = key(None, "m", "pin = region: upper corner", vector=True)
    velocity: tuple[float, ...] | None = key(None, "m/s", "initial velocity", vector=True)
    gap: float = key(0.25, doc="fluid particles closer than (l + l_b)/2 + gap l to the body are "
                     "not created (the body displaces the fluid it is placed in)", lo=0.0)


@dataclass
class Actuation:
    """A force along every spring of a set, following a time schedule (+: contract)."""

    body: int = key(doc="index of the body in [[body]]", lo=0)
    region_lo: tuple[float, ...] | None = key(None, "m", "only springs with both ends in the "
                                              "box [region_lo, region_hi] (default all)",
                                              vector=True)
    region_hi: tuple[float, ...] | None = key(None, "m", "upper corner of that box",
                                              vector=True)
    radial: tuple[float, ...] = key(factory=tuple, unit="m", doc="[r_min, r_max]: only springs "
                                    "with both ends at a distance from the body's `center` in "
                                    "that range (e.g. one layer of a shell)")
    schedule: str = key("linear", doc="linear: piecewise-linear through (times, forces), "
                        "constant beyond; pulses: `force` for `duration` every `period` "
                        "from `start` to `end`", choices=SCHEDULES)
    times: tuple[float, ...] = key(factory=tuple, unit="s", doc="linear: knot times "
                                   "(increasing)")
    forces: tuple[float, ...] = key(factory=tuple, unit="N", doc="linear: force at each knot "
                                    "(+: toward the other end, contract; -: expand)")
    unit: str = key("force", doc="force: `forces` / `force` in N on every spring; strain: "
                    "dimensionless, each spring carries k r0 times it, so a free body "
                    "contracts uniformly by that fraction (0.2: to 0.8 of its size)",
                    choices=UNITS)
    force: float = key(0.0, "N", "pulses: force of a pulse")
    start: float = key(0.0, "s", "pulses: first pulse", lo=0.0)
    period: float = key(1.0, "s", "pulses: time between pulse starts", lo=0.0, lo_open=True)
    duration: float = key(0.5, "s", "pulses: length of a pulse", lo=0.0, lo_open=True)
    end: float = key(1e30, "s", "pulses: no pulse starts after this", lo=0.0)


@dataclass
class Tap:
    """A faucet: emits fluid at a position with a velocity during a time window."""

    position: tuple[float, ...] = key(unit="m", doc="centre of the nozzle", vector=True)
    velocity: tuple[float, ...] = key(unit="m/s", doc="velocity of the emitted fluid (non-zero)",
                                      vector=True)
    radius: float = key(unit="m", doc="nozzle radius", lo=0.0, lo_open=True)
    end: float = key(unit="s", doc="window end", lo=0.0)
    start: float = key(0.0, "s", "window start", lo=0.0)


@dataclass
class Output:
    """What a run writes to its run directory."""

    frame_interval: float = key(0.02, "s", "simulated time between frames; 0: no frames",
                                lo=0.0)
    fields: tuple[str, ...] = key(factory=lambda: ("velocity", "density", "pressure",
                                                   "rest_density", "phase", "id", "ldens"),
                                  doc="point fields of the frames", choices=FRAME_FIELDS)
    walls_in_frames: bool = key(False, doc="write wall particles into the frames too")
    diagnostics_every: int = key(20, doc="steps between rows of diagnostics.csv", lo=1)
    checkpoint_every: int = key(2000, doc="steps between checkpoints", lo=1)
    checkpoint_seconds: float = key(120.0, "s", "wall-clock time between checkpoints", lo=0.0,
                                    lo_open=True)


@dataclass
class Scene:
    """A whole scene."""

    dim: int = key(doc="dimension", choices=(2, 3))
    domain: Domain = key(doc="the box")
    fluid: list[FluidBlock] = key(factory=list, doc="fluid blocks, [[fluid]] tables")
    body: list[Body] = key(factory=list, doc="telescopic bodies, [[body]] tables")
    actuation: list[Actuation] = key(factory=list, doc="spring forces, [[actuation]] tables")
    tap: list[Tap] = key(factory=list, doc="fluid emitters, [[tap]] tables")
    gravity: tuple[float, ...] | None = key(None, "m/s^2", "gravity; default -9.81 along the "
                                            "last axis", vector=True)
    gravity_ramp: float = key(0.0, "s", "gravity grows linearly from 0 over this time (a "
                              "quasi-static load); 0: full gravity from the start", lo=0.0)
    walls: Walls = key(factory=Walls)
    material: Material = key(factory=Material)
    solver: Solver = key(factory=Solver)
    output: Output = key(factory=Output)
    name: str = key("scene", doc="the scene's name")
    profile: str = key("default", doc="a named set of the keys a choice of method fixes: "
                       "default (the validated defaults) or paper (the paper's literal "
                       "choices, docs/method.md; telesph.profiles lists the keys); in a scene file "
                       "or --profile: fills the keys the paper fixes that the scene does not "
                       "set; in code: telesph.profiles.apply", choices=("default", "paper"))

    def gravity_vector(self) -> tuple[float, ...]:
        """Gravity with ``dim`` components; default -9.81 m/s^2 along the last axis."""
        if self.gravity is None:
            return tuple([0.0] * (self.dim - 1) + [-9.81])
        return tuple(float(g) for g in self.gravity)

    @property
    def spacing(self) -> float:
        """The fluid spacing l (m) that sets the support radius h."""
        if self.solver.spacing > 0:
            return self.solver.spacing
        if not self.fluid:
            raise SceneError("solver.spacing", 0.0, "required (> 0, m) when the scene has no "
                             "[[fluid]] block")
        return min(b.spacing for b in self.fluid)

    @property
    def support(self) -> float:
        """Kernel support radius h = support_ratio * l (m)."""
        return self.solver.support_ratio * self.spacing

    def sound_speed(self) -> float:
        """The sound speed c (m/s), given or derived from the tallest block under gravity."""
        c = self.material.sound_speed
        if c > 0:
            return c
        g = math.sqrt(sum(x * x for x in self.gravity_vector()))
        height = max([b.hi[-1] - b.lo[-1] for b in self.fluid]
                     + [t.position[-1] - self.domain.lo[-1] for t in self.tap], default=0.0)
        speeds = [b.velocity for b in self.fluid if b.velocity] + [t.velocity for t in self.tap]
        speed = max([math.sqrt(sum(u * u for u in v)) for v in speeds], default=0.0)
        c = 10.0 * max(math.sqrt(2.0 * g * height), speed)
        if not c > 0:
            raise SceneError("material.sound_speed", 0.0,
                             "cannot be derived without gravity, fluid or tap velocity; give "
                             "c > 0 (m/s)")
        return c

