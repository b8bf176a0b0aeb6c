"""A scene: everything a run needs, as dataclasses (SI units), and its validation.

Build one in code (``Scene(dim=2, domain=Domain(...), fluid=[FluidBlock(...)])``)
or load it from TOML (:mod:`telesph.scenefile`). Every field carries its
default, unit and allowed values in its metadata; :func:`validate` checks a
raw dict against them (the same path serves files, ``--set`` overrides and
scenes built in code) and ``docs/scenes.md`` is generated from them.
"""

from __future__ import annotations

import math
from dataclasses import MISSING, dataclass, field, fields

from .fluid import DENSITY_MODES, EOS_MODES, PRESSURE_FORMS
from .kernels import FAMILIES
from .walls import WALL_MODELS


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

    model: str = key("clamp", doc="clamp: the paper's (back onto the wall, v = 0); free_slip: "
                     "back onto the wall, normal v = 0; particles: boundary particles; none",
                     choices=WALL_MODELS)
    layers: int = key(0, doc="wall-particle layers; 0: enough to cover the kernel support",
                      lo=0, hi=8)
    volume: str = key("lattice", doc="wall-particle volume: lattice (the fluid lattice site's) "
                      "or akinci (1 / sum of W over wall particles)", choices=("lattice", "akinci"))
    viscosity: bool = key(True, doc="wall particles enter the viscosity sum at rest (no-slip)")


@dataclass
class Material:
    """The fluid's material and equation of state."""

    rest_density: float = key(1000.0, "kg/m^3", "rest density rho0", lo=0.0, lo_open=True)
    viscosity: float = key(0.0, "m^2/s", "kinematic viscosity nu (mu = nu rho0)", lo=0.0)
    sound_speed: float = key(0.0, "m/s", "sound speed c (k_press = c^2); 0: 10 sqrt(2 |g| H), H "
                             "the tallest block, or 10 x the fastest block speed", lo=0.0)
    eos: str = key("linear", doc="linear: p = c^2 (rho - rho0), the paper's (4); tait: "
                   "p = rho0 c^2 / gamma ((rho/rho0)^gamma - 1)", choices=tuple(EOS_MODES))
    gamma: float = key(7.0, doc="Tait exponent", lo=1.0)
    clamp_negative: bool = key(True, doc="clamp negative pressure to 0")
    mass: str = key("lattice", doc="particle mass: lattice (the initial lattice sums to rho0) "
                    "or spacing (rho0 l^d)", choices=("lattice", "spacing"))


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

    kernel: str = key("muller", doc="muller: poly6 / spiky / viscosity Laplacian (the paper's); "
                      "cubic_spline", choices=tuple(FAMILIES))
    support_ratio: float = key(1.5, doc="support radius h / fluid spacing l (the paper: 1.5)",
                               lo=1.0, hi=4.0)
    pressure_force: str = key("consistent", doc="consistent: Monaghan's symmetric form; paper: "
                              "(5), half the pressure gradient", choices=tuple(PRESSURE_FORMS))
    density: str = key("mass", doc="mass: summation (3); volume: rho0_i sum_j V0_j W_ij",
                       choices=tuple(DENSITY_MODES))
    dt: float = key(0.0, "s", "fixed time step; 0: adaptive from the CFL estimate", lo=0.0)
    cfl: float = key(0.4, doc="Courant factor of the sound-speed limit", lo=0.0, lo_open=True,
                     hi=1.0)
    force_dt: bool = key(False, doc="accept a fixed dt above twice the CFL estimate")
    t_end: float = key(1.0, "s", "end time", lo=0.0, lo_open=True)
    max_speed: float = key(0.0, "m/s", "a faster particle stops the run as diverged; 0: the "
                           "sound speed", lo=0.0)
    precision: str = key("float64", doc="floating-point precision", choices=("float64",
                                                                              "float32"))
    threads: int = key(0, doc="numba threads; 0: all cores", lo=0)
    serial: bool = key(False, doc="run the serial variant of every kernel")
    sort_every: int = key(1, doc="reorder particles in memory by cell every N steps", lo=1)


FRAME_FIELDS = ("velocity", "density", "pressure", "rest_density", "phase", "id", "acceleration",
                "mass")


@dataclass
class Output:
    """What a run writes to its run directory."""

    frame_interval: float = key(0.02, "s", "simulated time between frames; 0: no frames",
                                lo=0.0)
    fields: tuple[str, ...] = key(factory=lambda: ("velocity", "density", "pressure",
                                                   "rest_density", "phase", "id"),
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
    gravity: tuple[float, ...] | None = key(None, "m/s^2", "gravity; default -9.81 along the "
                                            "last axis", vector=True)
    walls: Walls = key(factory=Walls)
    material: Material = key(factory=Material)
    solver: Solver = key(factory=Solver)
    output: Output = key(factory=Output)
    name: str = key("scene", doc="the scene's name")

    def gravity_vector(self) -> tuple[float, ...]:
        """Gravity with ``dim`` components; default -9.81 m/s^2 along the last axis."""
        if self.gravity is None:
            return tuple([0.0] * (self.dim - 1) + [-9.81])
        return tuple(float(g) for g in self.gravity)

    @property
    def spacing(self) -> float:
        """The fluid spacing l (m) that sets the support radius: the smallest block's."""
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
        height = max(b.hi[-1] - b.lo[-1] for b in self.fluid)
        speed = max([math.sqrt(sum(u * u for u in b.velocity)) if b.velocity else 0.0
                     for b in self.fluid])
        c = 10.0 * max(math.sqrt(2.0 * g * height), speed)
        if not c > 0:
            raise SceneError("material.sound_speed", 0.0,
                             "cannot be derived without gravity or block velocity; give c > 0")
        return c

    def check(self) -> None:
        """Raise :class:`SceneError` on the first value the solver cannot use."""
        from .scenefile import to_dict, validate

        validate(to_dict(self, resolve=False))


def scene_fields(cls) -> list:
    """The dataclass fields of a scene section, in declaration order."""
    return list(fields(cls))
