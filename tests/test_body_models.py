"""The body-model study: its model keys, its story checks, its choice and how it assembles."""

import json

import pytest

from paper_figures import fig3
from telesph import profiles, scenefile
from validation import body_models as bm


def test_every_model_is_a_valid_scene_on_every_problem_scene():
    for name in bm.MODELS:
        keys = bm.model_keys(name)
        for scene in ("membrane_2d", "telescopic_box_2d"):
            sc = scenefile.load(scene, [f"{k}={json.dumps(v)}" for k, v in
                                        bm.expand(keys, 1).items()])
            assert sc.body[0].ldens == keys["body.ldens"], (name, scene)
        assert bm.conventional(keys)["body.ldens"] == "off"
        assert bm.conventional(keys)["body.body_pressure"] is False
        assert {k for k, v in bm.without_ldens(keys).items() if keys[k] != v} == {"body.ldens"}
    assert bm.MODELS["paper"][0] == profiles.PAPER
    assert bm.expand({"body.k": 1.0, "solver.dt": 0.1}, 2) == {
        "body[0].k": 1.0, "body[1].k": 1.0, "solver.dt": 0.1}


def _numbers(pre=27.8, pre_range=(27.7, 27.9), low=21.0, infl=28.4, final=27.4,
             final_range=(27.3, 27.5), sink=-0.7, rise=0.2):
    def window(h, rng=None):
        return {"com_height_m": h, "com_height_range_m": list(rng or (h, h)),
                "com_minus_surface_m": h - 30.0}
    return {"float before squeeze": window(pre, pre_range), "lowest after release": window(low),
            "inflated, end of hold": window(infl), "final float": window(final, final_range),
            "speeds_m_per_s": {"sinking, squeezed": sink, "rising, released": rise,
                               "rising, inflated": 0.3}}


def test_story_checks_pass_the_story_and_name_each_miss():
    assert all(c["passed"] for c in fig3.story(_numbers()).values())
    misses = {k for k, c in fig3.story(_numbers(infl=27.0, pre_range=(26.0, 28.0)))
              .items() if not c["passed"]}
    assert misses == {"rides higher inflated: higher float centre - inflated centre (m)",
                      "floats settled before the squeeze: centre's range over 4 s (m)"}
    sunk = fig3.story(_numbers(low=25.0, sink=0.1, final=15.0, final_range=(15, 15)))
    assert not sunk["sinks while squeezed: centre's speed (m/s)"]["passed"]
    assert not sunk["sinks: lowest centre after release - float centre (m)"]["passed"]
    assert not sunk["floats again: depth of the centre below the surface (m)"]["passed"]


def _result(values: dict) -> dict:
    return {"keys": {}, "about": "", "problems": {"p": {"checks": {
        k: bm._check(v, 1.0) for k, v in values.items()}}}}


def test_choice_is_the_model_meeting_every_target_else_none_and_the_best_is_reported():
    results = {"a": _result({"x": 0.5, "y": 0.9}), "b": _result({"x": 0.2, "y": 0.3}),
               "c": _result({"x": 2.0, "y": 0.1})}
    assert bm.choose(results) == "b" and bm.best(results) == "b"
    results["b"] = _result({"x": 0.2, "y": float("nan")})  # NaN (undecidable) misses
    assert bm.summary(results["b"])["misses"] == 1
    assert bm.choose(results) == "a"
    results["a"] = _result({"x": 1.5, "y": 0.9})
    assert bm.choose(results) is None and bm.best(results) == "b"  # 1 miss, worst 0.2


def test_assemble_takes_each_problem_from_its_newest_run_at_one_commit(tmp_path):
    one, two = tmp_path / "one", tmp_path / "two"
    res = {"keys": {"k": 1}, "about": "m", "problems": {"archimedes": {"checks": {}}}}
    prov = {"commit": "c1", "created_utc": "2026-12-18T10:00:00Z"}
    one.mkdir()
    bm.save_part(one / "m.json", res, prov)
    ext = {**res, "problems": {"extremes": {"checks": {}}}}
    bm.save_part(one / "m.json", ext, prov)  # a second run of another problem adds to it
    two.mkdir()
    bm.save_part(two / "m.json", res, {**prov, "created_utc": "2026-12-18T11:00:00Z"})
    out, commits = bm.assemble([one, two], ["m"])
    assert list(out["m"]["problems"]) == ["archimedes", "extremes"]
    assert commits == {"archimedes": "c1", "extremes": "c1"}
    bm.save_part(two / "m.json", res, {"commit": "c2", "created_utc": "2026-12-18T12:00:00Z"})
    bm.save_part(two / "n.json", ext, {"commit": "c3", "created_utc": "2026-12-18T12:00:00Z"})
    with pytest.raises(SystemExit, match="different commits"):
        bm.assemble([one, two], ["m", "n"])


def test_assemble_adds_new_problems_to_a_results_document(tmp_path):
    doc = {"provenance": {"created_utc": "2026-12-18T10:00:00Z"},
           "commits": {"archimedes": "c1"},
           "models": {"m": {"keys": {"k": 1}, "about": "m",
                            "problems": {"archimedes": {"checks": {"x": 1}}}}}}
    (tmp_path / "doc.json").write_text(json.dumps(doc))
    new = tmp_path / "new"
    new.mkdir()
    res = {"keys": {"k": 1}, "about": "m", "problems": {"archimedes_3d": {"checks": {}}}}
    bm.save_part(new / "m.json", res, {"commit": "c2", "created_utc": "2026-12-18T11:00:00Z"})
    out, commits = bm.assemble([tmp_path / "doc.json", new], ["m"])
    assert out["m"]["problems"]["archimedes"] == {"checks": {"x": 1}}
    assert commits == {"archimedes": "c1", "archimedes_3d": "c2"}


def test_runner_measures_a_shared_run_of_the_same_scene_at_this_commit(tmp_path):
    from telesph.provenance import git_commit
    from validation import archimedes

    sc = archimedes.scene(True, part="b")
    other = archimedes.scene(True, part="a")

    def fake(name: str, scene, commit, status="completed", as_scene=True):
        d = tmp_path / "shared" / name
        d.mkdir(parents=True)
        (d / "scene.toml").write_text(scenefile.dumps(scene))
        (d / "run.json").write_text(json.dumps({"status": status, "commit": commit,
                                                "as_scene": as_scene}))
        return d

    fake("old", sc, "0" * 40)  # another commit: not the same code
    fake("stopped", sc, git_commit(), status="stopped")  # not finished
    fake("prepared", sc, git_commit(), as_scene=False)  # its state set, or cut short
    fake("a", other, git_commit())
    runner = bm.Runner(tmp_path / "study", shared=[tmp_path / "shared"])
    assert runner._same_scene(other) == tmp_path / "shared" / "a"
    assert runner._same_scene(sc) is None
    fresh = bm.Runner(tmp_path / "study", shared=[tmp_path / "shared"])
    good = fake("good", sc, git_commit())
    assert fresh._same_scene(sc) == good
    assert fresh.run("archimedes", "b", {}, lambda: sc, {}) == good  # measured, not run
    assert not (tmp_path / "study").exists()
    assert bm.Runner(tmp_path / "study")._same_scene(sc) is None  # nothing shared


@pytest.mark.slow
@pytest.mark.xdist_group("validation_quick")  # on the worker that holds the quick validation
def test_quick_study_of_the_default_model(tmp_path, quick_validation, capsys):
    """Every problem of the study, coarse and short, on the shipped body model: it runs
    through run directories, every check has a value, and the Archimedes part holds. The
    quick validation ran the same Archimedes scenes (the shipped model is the validation's
    default): they are measured there, not run again (``--runs-from``)."""
    name = "rest_volume_hybrid"
    assert bm.model_keys(name)["body.ldens"] == scenefile.load("membrane_2d").body[0].ldens
    runs = quick_validation[0] / "runs"
    code = bm.main(["--quick", "--out", str(tmp_path), "--models", name, "--runs-from",
                    str(runs)])
    shared = [ln for ln in capsys.readouterr().out.splitlines() if "the same scene ran in" in ln]
    for part in ("a3d", "b3d", "a", "b"):  # the Archimedes runs of both studies' default
        assert any(ln.startswith(f"archimedes / {part}_") for ln in shared), (part, shared)
    doc = json.loads((tmp_path / "body_models_quick.json").read_text())
    assert code == (0 if doc["chosen"] else 1)
    problems = doc["models"][name]["problems"]
    assert set(problems) == set(bm.PROBLEMS)
    for p, r in problems.items():
        assert r["checks"], p
        for c in r["checks"].values():
            assert c["value"] is not None, p
    arch = problems["archimedes"]["checks"]
    assert arch["(c) |sink threshold - sqrt(0.7)|"]["passed"]
    assert (tmp_path / "body_models_quick.md").read_text().count("|") > 20
    assert (tmp_path / "body_models_quick.png").stat().st_size > 0
