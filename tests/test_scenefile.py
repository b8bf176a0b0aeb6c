"""Scene files: every kind of bad input gets one clear error; overrides reach the solver."""

import math
import subprocess
import sys

import pytest
from conftest import BODY, TINY

from telesph import Simulation, scenefile, scenes
from telesph.scene import SceneError


@pytest.fixture
def tiny(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(TINY)
    return path


def error(path, *sets):
    with pytest.raises(SceneError) as info:
        scenefile.load(str(path), sets)
    return str(info.value)


def test_tiny_scene_loads(tiny):
    sc = scenefile.load(str(tiny))
    assert sc.dim == 2 and sc.fluid[0].spacing == 0.04 and sc.solver.t_end == 0.05


@pytest.mark.parametrize("sets,expect", [
    (["solver.dtt=1e-4"], ["tiny.toml", "solver.dtt", "did you mean 'dt'"]),
    (["walls.modle=clamp"], ["walls.modle", "did you mean 'model'"]),
    (["fluidd.spacing=1"], ["fluidd", "did you mean 'fluid'"]),
    (["solver.dt='fast'"], ["solver.dt = 'fast'", "a number"]),
    (["solver.threads=1.5"], ["solver.threads = 1.5", "an integer"]),
    (["walls.viscosity=1"], ["walls.viscosity = 1", "true or false"]),
    (["walls.pressure=adami"], ["walls.pressure = 'adami'", "mirror", "extrapolated"]),
    (["walls.pressure=extrapolated"], ["walls.pressure = 'extrapolated'",
                                       "walls.model = particles", "clamp"]),
    (["solver.kernel=gauss"], ["solver.kernel = 'gauss'", "muller", "cubic_spline"]),
    (["fluid[0].spacing=0"], ["fluid[0].spacing = 0", "> 0", "(m)"]),
    (["fluid[0].spacing=-0.01"], ["fluid[0].spacing = -0.01", "> 0"]),
    (["material.rest_density=0"], ["material.rest_density = 0", ">= 0.001", "kg/m^3"]),
    (["solver.dt=-1e-4"], ["solver.dt = -0.0001", ">= 0"]),
    (["material.viscosity=nan"], ["material.viscosity = nan", "finite"]),
    (["fluid[0].hi=[0.2, inf]"], ["fluid[0].hi[1] = inf", "finite"]),
    (["fluid[0].hi=[0.2]"], ["fluid[0].hi", "2 numbers"]),
    (["fluid[0].hi=[1.0, 0.4]"], ["fluid[0].hi[0] = 1.0", "outside the domain", "0.8"]),
    (["fluid[0].lo=[-0.1, 0.0]"], ["fluid[0].lo[0] = -0.1", "outside the domain"]),
    (["domain.hi=[0.8, -1.0]"], ["domain.hi[1]", "> domain.lo[1]"]),
    (["fluid[3].spacing=0.1"], ["fluid[3]", "no such entry", "1 fluid"]),
    (["solver.dt=0.01"], ["solver.dt = 0.01", "CFL estimate", "force_dt"]),
    (["dim=4"], ["dim = 4", "2", "3"]),
    (["output.fields=['velocity', 'vorticity']"], ["output.fields = 'vorticity'", "density"]),
    (["nokey"], ["--set", "KEY=VALUE"]),
])
def test_bad_input_gives_one_clear_error(tiny, sets, expect):
    msg = error(tiny, *sets)
    for part in expect:
        assert part in msg, (part, msg)





@pytest.mark.parametrize("sets,expect", [
    (["body[0].shape=cube"], ["body[0].shape = 'cube'", "box", "sheet"]),
    (["body[0].ldens=rest_volume"], ["body[0].ldens", "solver.density = 'volume'"]),
    (["body[0].ldens=literal"], ["body[0].ldens = 'literal'", "body_pressure = true",
                                 "ldens = 'body_fluid'"]),
    (["body[0].pin=rim"], ["body[0].pin", "sheet or cap"]),
    (["body[0].pin=region"], ["body[0].pin_lo", "pin_hi"]),
    (["body[0].hi=[0.9, 0.2]"], ["body[0]", "outside the domain"]),
    (["body[0].spacing=0.5"], ["body[0]", "at least 2"]),
    (["body[0].specific_gravity=0"], ["body[0].specific_gravity = 0", "> 0"]),
    (["body[0].h_spr=1.0"], ["body[0].h_spr = 1.0", "> 1"]),
])
def test_bad_body_input_gives_one_clear_error(tiny, sets, expect):
    tiny.write_text(TINY + BODY)
    msg = error(tiny, *sets)
    for part in expect:
        assert part in msg, (part, msg)


def test_literal_ldens_with_body_pressure_loads(tiny):
    """The alias refused above is only the one without body-body pressure."""
    tiny.write_text(TINY + BODY)
    sc = scenefile.load(str(tiny), ["body[0].ldens=literal", "body[0].body_pressure=true"])
    assert sc.body[0].ldens == "literal" and sc.body[0].body_pressure


def test_bad_actuation_and_tap_input(tiny):
    tiny.write_text(TINY + BODY + "[[actuation]]\nbody = 1\ntimes = [0.0]\nforces = [1.0]\n")
    assert "actuation[0].body = 1" in error(tiny)
    tiny.write_text(TINY + BODY + "[[actuation]]\nbody = 0\ntimes = [0.0, 1.0]\n"
                    "forces = [1.0]\n")
    assert "actuation[0].forces" in error(tiny)
    tiny.write_text(TINY + "[[tap]]\nposition = [0.5, 0.5]\nvelocity = [0.0, 0.0]\n"
                    "radius = 0.05\nend = 1.0\n")
    assert "tap[0].velocity" in error(tiny)


def test_body_displaces_the_fluid_it_is_placed_in(tiny):
    tiny.write_text(TINY + BODY.replace("[0.4, 0.1]", "[0.05, 0.1]").replace("[0.5, 0.2]",
                                                                            "[0.15, 0.2]"))
    sim = Simulation(scenefile.load(str(tiny)))
    P = sim.particles
    from scipy.spatial import cKDTree

    gap = cKDTree(P.x[P["phase"] == 1]).query(P.x[P["phase"] == 0])[0].min()
    assert gap >= 0.5 * (0.04 + 0.02) + 0.25 * 0.04 - 1e-12
    assert P.count(0) < 50


def test_overlapping_blocks_are_refused(tiny):
    text = TINY + "[[fluid]]\nlo = [0.1, 0.0]\nhi = [0.3, 0.2]\nspacing = 0.04\n"
    tiny.write_text(text)
    msg = error(tiny)
    assert "fluid[1]" in msg and "overlaps fluid[0]" in msg


def test_adjacent_blocks_are_accepted(tiny):
    tiny.write_text(TINY + "[[fluid]]\nlo = [0.2, 0.0]\nhi = [0.4, 0.2]\nspacing = 0.04\n")
    assert len(scenefile.load(str(tiny)).fluid) == 2


def test_missing_required_key_and_bad_toml(tiny, tmp_path):
    tiny.write_text(TINY.replace("spacing = 0.04", ""))
    assert "fluid[0].spacing: required" in error(tiny)
    bad = tmp_path / "bad.toml"
    bad.write_text("dim = [")
    assert "not valid TOML" in error(bad)
    assert "did you mean 'dam_break_2d'" in error("dam_brake_2d")


def test_force_dt_accepts_a_large_dt(tiny):
    sc = scenefile.load(str(tiny), ["solver.dt=0.01", "solver.force_dt=true"])
    assert sc.solver.dt == 0.01


def test_overrides_reach_the_solver(tiny):
    sc = scenefile.load(str(tiny), ["solver.kernel=cubic_spline", "solver.support_ratio=2",
                                    "material.viscosity=0.02", "walls.model=particles",
                                    "gravity=[0.0, -5.0]", "material.eos=tait"])
    sim = Simulation(sc)
    assert sim.k.kc[0] == 1.0 and sim.k.h == pytest.approx(0.08)
    assert sim.k.nu == 0.02 and sim.k.eos == 1
    assert list(sim.k.gravity[:2]) == [0.0, -5.0]
    assert sim.particles.count(-1) > 0
    assert sim.k.sound_speed == pytest.approx(10 * math.sqrt(2 * 5.0 * 0.4))


def test_builtin_files_match_the_python_builders():
    pairs = {"dam_break_2d": scenes.dam_break(2, spacing=0.01),
             "dam_break_3d": scenes.dam_break(3),
             "hydrostatic_2d": scenes.hydrostatic(2),
             "hydrostatic_3d": scenes.hydrostatic(3, spacing=0.05)}
    assert set(scenefile.builtin_names()) >= set(pairs)
    for name, built in pairs.items():
        assert scenefile.to_dict(scenefile.load(name)) == scenefile.to_dict(built), name


def test_resolved_dump_loads_back_identically(tiny, tmp_path):
    sc = scenefile.load(str(tiny), ["solver.kernel=cubic_spline"])
    out = tmp_path / "resolved.toml"
    out.write_text(scenefile.dumps(sc))
    again = scenefile.load(str(out))
    assert scenefile.to_dict(again) == scenefile.to_dict(sc)


def test_cli_reports_user_mistakes_without_traceback(tiny):
    r = subprocess.run([sys.executable, "-m", "telesph.cli", "run", str(tiny), "--set",
                        "solver.dtt=1"], capture_output=True, text=True)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    assert r.stderr.strip().count("\n") == 0 and "did you mean 'dt'" in r.stderr


def test_scene_reference_doc_is_current_and_complete():
    from pathlib import Path

    from telesph.scenedoc import reference

    doc = Path(__file__).resolve().parent.parent / "docs" / "scenes.md"
    assert doc.read_text() == reference(), "regenerate: python -m telesph.scenedoc > docs/scenes.md"
    for line in reference().splitlines():
        if line.startswith("| `"):
            assert line.rstrip().split("|")[-2].strip(), f"undocumented key: {line}"
