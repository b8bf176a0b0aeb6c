"""Scene profiles: ``profile = "paper"`` / ``--profile paper`` fill the keys the paper fixes,
the scene's own keys win, and scenes without a profile load as before."""

import contextlib
import io
import tomllib

import pytest
from conftest import BODY as TINY_BODY
from conftest import TINY_BARE as TINY  # no fluid keys: the profile fills them all

from telesph import Simulation, profiles, scenefile
from telesph.cli import main
from telesph.scene import Body, Material, Scene, SceneError, Solver, Walls

PAPER_VALUES = {"solver.kernel": "muller", "solver.support_ratio": 1.5,
                "solver.pressure_force": "paper", "solver.density": "mass",
                "material.eos": "linear", "walls.model": "clamp",
                "material.artificial_viscosity": 0.0}
BODY = TINY_BODY.replace('ldens = "body_fluid"\n', "")  # no body keys: the profile fills them
SECOND_BODY = BODY.replace("[0.4, 0.1]", "[0.6, 0.1]").replace("[0.5, 0.2]", "[0.7, 0.2]")


def value(d: dict, path: str):
    """The value at a dotted key path of a to_dict dict."""
    for part in path.split("."):
        d = d[part]
    return d


def write(tmp_path, text: str, name: str = "scene.toml"):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def test_paper_profile_fills_the_papers_keys():
    d = scenefile.to_dict(scenefile.load("dam_break_2d", ["profile=paper"]))
    assert d["profile"] == "paper"
    for path, v in PAPER_VALUES.items():
        assert value(d, path) == v, path


def test_the_scenes_own_keys_keep_their_values(tmp_path):
    path = write(tmp_path, 'profile = "paper"\n' + TINY.replace(
        "[solver]", '[walls]\nmodel = "particles"\n[solver]\nkernel = "wendland"'))
    scene, report = scenefile.load_with_report(path)
    assert scene.walls.model == "particles" and scene.solver.kernel == "wendland"
    assert scene.solver.pressure_force == "paper" and scene.material.eos == "linear"
    assert report.name == "paper"
    assert dict((k, (mine, theirs)) for k, mine, theirs in report.kept) == {
        "walls.model": ("particles", "clamp"), "solver.kernel": ("wendland", "muller")}
    filled = dict(report.filled)
    assert filled["solver.pressure_force"] == "paper" and "walls.model" not in filled
    # a --set is the scene's own too
    again = scenefile.load(path, ["solver.support_ratio=2.0"])
    assert again.solver.support_ratio == 2.0


def test_resolution_leaves_the_callers_dict_alone():
    raw, _ = scenefile.read_raw("dam_break_2d")
    raw["profile"] = "paper"
    before = repr(raw)
    resolved, _ = profiles.resolve(raw)
    assert repr(raw) == before and resolved["solver"]["pressure_force"] == "paper"
    # every way to a Scene resolves: validate (validation.runs.with_sets) and typed too
    assert scenefile.validate(raw).solver.pressure_force == "paper"
    assert scenefile.typed(raw).solver.pressure_force == "paper" and repr(raw) == before


def test_cli_profile_equals_the_files_profile(tmp_path):
    path = write(tmp_path, TINY + BODY)
    in_file = write(tmp_path, 'profile = "paper"\n' + TINY + BODY, "paper.toml")
    from_cli = scenefile.to_dict(scenefile.load(path, ["profile=paper"]))
    assert scenefile.to_dict(scenefile.load(in_file)) == from_cli
    assert from_cli["body"][0]["ldens"] == "literal"
    # --profile is --set profile=NAME before the other --set: the others are the scene's own
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["show", path, "--profile", "paper", "--set", "walls.model=none"]) == 0
    shown = tomllib.loads(out.getvalue())
    assert shown["profile"] == "paper" and shown["walls"]["model"] == "none"
    assert shown["solver"]["pressure_force"] == "paper"


def test_profile_given_twice_differently_is_refused(tmp_path, capsys):
    path = write(tmp_path, TINY)
    assert main(["show", path, "--profile", "paper", "--set", "profile=default"]) == 2
    err = capsys.readouterr().err
    assert "--profile" in err and "profile=default" in err
    assert main(["show", path, "--profile", "paper", "--set", 'profile="paper"']) == 0


def test_unknown_profile_names_file_key_and_allowed(tmp_path):
    path = write(tmp_path, 'profile = "papr"\n' + TINY)
    with pytest.raises(SceneError) as info:
        scenefile.load(path)
    text = str(info.value)
    assert path in text and "profile" in text and "'papr'" in text
    assert "default" in text and "paper" in text
    with pytest.raises(SceneError, match="profile = 3"):
        scenefile.load("dam_break_2d", ["profile=3"])


def test_body_keys_apply_to_every_body_that_does_not_set_them(tmp_path):
    path = write(tmp_path, 'profile = "paper"\n' + TINY + BODY
                 + SECOND_BODY.replace('shape = "box"', 'shape = "box"\nldens = "off"'))
    scene, report = scenefile.load_with_report(path)
    assert [b.ldens for b in scene.body] == ["literal", "off"]
    assert [b.body_pressure for b in scene.body] == [True, True]
    assert ("body[1].ldens", "off", "literal") in report.kept
    assert ("body[0].ldens", "literal") in report.filled


def test_default_profile_is_the_shipped_defaults():
    body = Body(shape="box", spacing=0.1)
    sections = {"solver": Solver(), "material": Material(), "walls": Walls(), "body": body}
    assert set(profiles.PROFILES) == {"default", "paper"}
    assert set(profiles.PROFILES["default"]) == set(profiles.PROFILES["paper"])
    for path, v in profiles.PROFILES["default"].items():
        section, name = path.split(".")
        assert getattr(sections[section], name) == v, path
    assert profiles.PROFILES["default"] == profiles.DEFAULT
    assert set(profiles.SOURCES["paper"]) == set(profiles.PAPER)
    # the schema's choices are the profiles
    assert Scene.__dataclass_fields__["profile"].metadata["choices"] == tuple(profiles.PROFILES)


def test_every_profile_key_is_a_scene_key_and_every_value_is_valid(tmp_path):
    for path in profiles.PAPER:
        assert profiles.field_of(path).name == path.split(".")[-1]
    with pytest.raises(KeyError):
        profiles.field_of("solver.kernle")
    # one body, every profile key written into the raw scene: each value is typed and checked
    raw = tomllib.loads(TINY + BODY)
    for name, prof in profiles.PROFILES.items():
        for path, v in prof.items():
            section, key = path.split(".")
            tables = raw[section] if section == "body" else [raw.setdefault(section, {})]
            for t in tables:
                t[key] = v
        d = scenefile.to_dict(scenefile.validate(raw, name))
        for path, v in prof.items():
            section, key = path.split(".")
            got = d[section][0][key] if section == "body" else d[section][key]
            assert got == v and type(got) is type(v), (name, path)


def test_resolved_paper_scene_round_trips(tmp_path):
    scene = scenefile.load(write(tmp_path, TINY + BODY), ["profile=paper"])
    text = scenefile.dumps(scene)
    assert tomllib.loads(text)["profile"] == "paper"
    again = scenefile.load(write(tmp_path, text, "resolved.toml"))
    assert scenefile.to_dict(again) == scenefile.to_dict(scene)
    # every key explicit: the profile fills nothing on reload
    _, report = scenefile.load_with_report(str(tmp_path / "resolved.toml"))
    assert report.filled == () and report.kept


def test_scenes_without_a_profile_load_as_before(monkeypatch, tmp_path):
    """No ``profile`` key: the scene, its dict and its file are those from before profiles."""
    loaded = {n: scenefile.to_dict(scenefile.load(n)) for n in scenefile.builtin_names()}
    for name, d in loaded.items():
        raw, _ = scenefile.read_raw(name)
        assert "profile" not in raw and "profile" not in d, name
        assert scenefile.load(name).profile == "default"
        assert "profile" not in tomllib.loads(scenefile.dumps(scenefile.load(name)))
    # the same dicts with the resolution switched off
    monkeypatch.setattr(profiles, "resolve", lambda raw, source=None: (raw, None))
    for name, d in loaded.items():
        assert scenefile.to_dict(scenefile.load(name)) == d, name


def test_a_state_from_before_profiles_still_matches(tmp_path):
    """A checkpoint's scene text has no ``profile`` line before profiles: it matches."""
    sim = Simulation(scenefile.load(write(tmp_path, TINY)))
    state = sim.get_state()
    assert "profile" not in bytes(state["scene"]).decode()
    Simulation(scenefile.load(write(tmp_path, TINY))).set_state(state)
    paper = Simulation(scenefile.load(write(tmp_path, TINY), ["profile=paper"]))
    with pytest.raises(SceneError, match="another scene"):
        paper.set_state(state)


def test_show_prints_the_profile_header(capsys):
    assert main(["show", "dam_break_2d", "--profile", "paper",
                 "--set", "walls.model=particles"]) == 0
    out = capsys.readouterr().out
    lines = out.splitlines()
    assert lines[0] == '# profile "paper": the paper\'s literal choices (docs/method.md)'
    assert lines[1].startswith('# set by the profile: solver.kernel = "muller"')
    assert 'solver.pressure_force = "paper"' in lines[1]
    assert lines[2] == ('# kept the scene\'s own: walls.model = "particles" (the profile\'s: '
                        '"clamp")')
    shown = tomllib.loads(out)
    assert shown["profile"] == "paper" and shown["walls"]["model"] == "particles"
    assert shown == scenefile.to_dict(scenefile.load("dam_break_2d", ["profile=paper",
                                                                      "walls.model=particles"]))
    assert main(["show", "dam_break_2d"]) == 0
    assert capsys.readouterr().out.splitlines()[0] == '# profile "default": the validated defaults'


def test_apply_sets_every_key_on_a_code_built_scene():
    scene = scenefile.load("membrane_2d")
    scene.solver.kernel = "wendland"
    scene.body[0].ldens = "off"
    paper = profiles.apply(scene, "paper")
    assert paper.profile == "paper" and scene.profile == "default"
    assert paper.solver.kernel == "muller" and scene.solver.kernel == "wendland"
    assert paper.body[0].ldens == "literal" and paper.body[0].body_pressure is True
    for path, v in PAPER_VALUES.items():
        assert value(scenefile.to_dict(paper), path) == v, path
    # the copy is a valid scene and stays what it is through Simulation's typed copy
    d = scenefile.to_dict(paper, resolve=False)
    assert scenefile.to_dict(scenefile.typed(d), resolve=False) == d
    back = profiles.apply(paper, "default")
    assert back.profile == "default" and back.solver.pressure_force == Solver().pressure_force
    with pytest.raises(SceneError, match="profile"):
        profiles.apply(scene, "nope")


def test_report_text_of_numbers_and_booleans():
    report = profiles.ProfileReport("paper", (("solver.support_ratio", 1.5),),
                                    (("body[0].body_pressure", False, True),
                                     ("solver.kernel", "muller", "muller")))
    assert report.lines()[1:] == [
        "# set by the profile: solver.support_ratio = 1.5",
        "# kept the scene's own: body[0].body_pressure = false (the profile's: true), "
        'solver.kernel = "muller" (the profile\'s too)']
