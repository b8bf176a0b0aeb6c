"""Each stage reads and writes only what it declares (where that can be checked).

For every stage of a few probe scenes (body, tap, actuation, particle walls
with extrapolated pressure; clamp walls; 3D), run from a mid-run state:

- writes: no particle field, clock, neighbour list, scratch, slot map or tap
  state changes that the stage does not declare it writes;
- reads: with every float particle field it neither reads nor writes set to
  NaN (and the clock's time and dt too, when it declares neither), what it
  writes comes out bitwise as from the clean state. (Integer fields and the
  lists are not poisoned: a garbage index would write out of bounds.)
"""

import copy
import warnings

import numpy as np
import pytest
from kernel_pass import PROBE_2D, PROBE_3D

from telesph import Simulation, scenefile

CLOCK = ("t", "dt", "step", "v_max", "a_max", "cfl_dt", "warned_dt", "walls_stalled")
PROBES = [("2d", PROBE_2D, ("walls.pressure=extrapolated",)),
          ("2d clamp", PROBE_2D, ("walls.model=clamp", "body[0].ldens=literal",
                                  "body[0].body_pressure=true")),
          ("3d", PROBE_3D, ())]


def _snapshot(ctx) -> dict:
    P = ctx.particles
    out = {f"particles/{k}": v for k, v in P.state().items()}
    out |= {f"clock.{k}": getattr(ctx.clock, k) for k in CLOCK}
    out["lists"] = (ctx.lists.start.copy(), ctx.lists.index.copy(), ctx.lists.builds)
    s = ctx.scratch
    out["scratch"] = (s.group_force.copy(), s.corr.copy(), s.collision_loops,
                      s.collision_contacts)
    out["bodies"] = ctx.bodies.slot.copy() if ctx.bodies is not None else None
    out["taps"] = [(e.t_last, e.travelled, e.emitted) for e in ctx.emitters]
    return out


def _same(a, b) -> bool:
    if isinstance(a, tuple | list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, np.ndarray):
        return a.shape == b.shape and np.array_equal(a, b, equal_nan=a.dtype.kind == "f")
    return a == b or (a != a and b != b)


def _declared(key: str, names: tuple[str, ...]) -> bool:
    """Whether a snapshot key is covered by a stage's declared names."""
    if key.startswith("particles/"):
        return "*" in names or key.split("/", 1)[1] in names
    if key.startswith("clock."):
        return "clock" in names or key in names
    return key in names


def _poisoned(ctx, stage):
    """A copy of the context with every undeclared float field (and clock time) NaN."""
    ctx = copy.deepcopy(ctx)
    P = ctx.particles
    used = set(stage.reads) | set(stage.writes)
    for name, arr in P.arrays.items():
        if name not in used and "*" not in used and arr.dtype.kind == "f":
            arr[: P.n] = np.nan
    if not used & {"clock", "clock.t"}:
        ctx.clock.t = np.nan
    if not used & {"clock", "clock.dt"}:
        ctx.clock.dt = np.nan
    return ctx


@pytest.mark.parametrize("label,text,sets", PROBES, ids=[p[0] for p in PROBES])
def test_stages_touch_only_what_they_declare(tmp_path, label, text, sets):
    path = tmp_path / "probe.toml"
    path.write_text(text)
    sim = Simulation(scenefile.load(str(path), (*sets, "solver.serial=true")))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sim.run(steps=3)
        for stage in sim.stages:
            before = _snapshot(sim.ctx)
            clean = copy.deepcopy(sim.ctx)
            stage.run(clean)
            after = _snapshot(clean)
            changed = [k for k in before if not _same(before[k], after[k])]
            undeclared = [k for k in changed if not _declared(k, stage.writes)]
            assert not undeclared, f"{stage.name} writes {undeclared} undeclared"
            dirty = _poisoned(sim.ctx, stage)
            stage.run(dirty)
            got = _snapshot(dirty)
            wrong = [k for k in after if _declared(k, stage.writes)
                     and not _same(after[k], got[k])]
            assert not wrong, f"{stage.name} reads undeclared fields: {wrong} differ"
            stage.run(sim.ctx)  # go on to the next stage from this one's result
        sim.ctx.clock.advance()


def test_the_check_catches_an_undeclared_read_and_write(tmp_path):
    path = tmp_path / "probe.toml"
    path.write_text(PROBE_2D)
    sim = Simulation(scenefile.load(str(path), ("solver.serial=true",)))
    sim.run(steps=2)
    stage = next(s for s in sim.stages if s.name.startswith("pressure ("))
    lying = copy.copy(stage)
    lying.reads = tuple(r for r in stage.reads if r != "rho")
    dirty = _poisoned(sim.ctx, lying)
    lying.run(dirty)
    assert np.isnan(dirty.particles["p"]).any()  # rho read though not declared: caught
    lying.writes = ("p",)
    clean = copy.deepcopy(sim.ctx)
    clean.particles["p_bb"][:] = -1.0
    lying.run(clean)
    assert not (clean.particles["p_bb"] == -1.0).all()  # p_bb written though not declared


def test_simulation_holds_the_scene_the_context_and_the_plan_only(tmp_path):
    path = tmp_path / "probe.toml"
    path.write_text(PROBE_2D)
    sim = Simulation(scenefile.load(str(path)))
    assert set(vars(sim)) == {"scene", "ctx", "plan"}
    text = sim.describe_plan()
    for stage in sim.stages:  # telesph plan prints what each stage reads and writes
        assert f"reads {', '.join(stage.reads)}; writes {', '.join(stage.writes)}" in text


def test_a_scene_loaded_then_built_is_checked_and_its_bodies_made_once(tmp_path, monkeypatch):
    from telesph import shapes

    path = tmp_path / "probe.toml"
    path.write_text(PROBE_2D.replace("probe_2d", "probe_once"))  # not checked before
    calls = {"checks": 0, "bodies": 0}
    checks, positions = scenefile._cross_checks, shapes.body_positions

    def counted_checks(scene):
        calls["checks"] += 1
        return checks(scene)

    def counted_positions(body, dim):
        calls["bodies"] += 1
        return positions(body, dim)

    monkeypatch.setattr(scenefile, "_cross_checks", counted_checks)
    monkeypatch.setattr(shapes, "body_positions", counted_positions)
    sim = Simulation(scenefile.load(str(path)))
    assert calls == {"checks": 1, "bodies": 1}
    assert sim.particles.count(1) > 0
    Simulation(scenefile.load(str(path), ("body[0].k=2e4",)))  # another scene: checked again
    assert calls == {"checks": 2, "bodies": 2}
