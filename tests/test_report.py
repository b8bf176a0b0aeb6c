"""The generated documents: the committed ones are what the committed results give, their
links resolve, and a summary merged from several commits says so."""

import json
import re

import pytest

from report import __main__ as report
from report import studies_doc, validation_doc
from report.common import DOCS, ROOT


def test_committed_docs_are_generated_from_committed_results():
    assert report.stale() == [], "run `python -m report docs` and commit the result"


def test_generated_links_resolve():
    for name in report.DOCUMENTS:
        text = (DOCS / name).read_text()
        for target in re.findall(r"\]\(([^)#]+)\)", text):
            if "://" not in target:
                assert (DOCS / target).exists(), (name, target)


@pytest.mark.parametrize("study, stem", [("defaults", "defaults"),
                                         ("body_models", "body_models")])
def test_a_study_writes_only_under_its_output_folder(study, stem, tmp_path, monkeypatch):
    """A tracked file changed outside an output folder marks the checkout dirty, and each
    later study of ``python -m report all`` would record another commit: the studies'
    pages are the report's to write."""
    import importlib

    module = importlib.import_module(f"validation.{study}")
    doc = json.loads((ROOT / "validation" / "output" / f"{stem}.json").read_text())
    page = (DOCS / f"{stem}.md").read_text()
    monkeypatch.setattr(module, "DEFAULT_OUT", tmp_path)  # the full study's own folder
    module.write_outputs(doc, tmp_path, stem)
    assert (DOCS / f"{stem}.md").read_text() == page
    assert {p.name for p in tmp_path.iterdir()} >= {f"{stem}.md"}
    assert report.documents()[f"{stem}.md"] == page


def test_a_study_page_without_results_says_how_to_make_them(tmp_path):
    assert "python -m validation.defaults" in studies_doc.defaults_page(tmp_path, tmp_path)
    assert "python -m validation.body_models" in studies_doc.body_models_page(tmp_path,
                                                                              tmp_path)


def _summary(commits):
    cases = {n: {"commit": c, "created_utc": "2026-01-01T00:00:00Z", "wall_s": 1.0}
             for n, c in zip(("hydrostatic", "damped_spring"), commits, strict=True)}
    checks = [{"case": n, "metric": f"{n} metric", "value": 1.0, "reference": 1.0,
               "tolerance": 0.1, "passed": n == "hydrostatic", "note": ""} for n in cases]
    return {"commit": commits[0], "created_utc": "2026-01-01T00:00:00Z", "quick": True,
            "machine": {"cpu_model": "cpu", "cpu_count": 2}, "cases": cases, "checks": checks}


def test_validation_page_shows_mixed_commits(tmp_path):
    (tmp_path / "summary.json").write_text(json.dumps(_summary(["a" * 40, "b" * 40])))
    text = validation_doc.markdown(tmp_path, tmp_path)
    assert "ran at 2 different commits" in text
    assert "`aaaaaaa`" in text and "`bbbbbbb`" in text
    assert "1 of 2 checks pass, 1 miss." in text
    (tmp_path / "summary.json").write_text(json.dumps(_summary(["a" * 40, "a" * 40])))
    text = validation_doc.markdown(tmp_path, tmp_path)
    assert "Every case ran at commit `aaaaaaa`" in text


def test_regenerate_commands_cover_every_package():
    mods = [c[1] for c in report.commands(True, ROOT / "x")]
    assert {"validation", "paper_figures", "benchmarks"} <= set(mods)
    assert all("--quick" in c and "--out" in c for c in report.commands(True, ROOT / "x"))
    full = [c[1] for c in report.commands(False, None)]  # the quick tolerances follow the
    assert full.index("validation.quick_tolerances") == full.index("validation") + 1  # runs
    again = report.commands(False, None, resume=True)
    assert [c[1] for c in again if "--resume" in c] == [
        "validation", "validation._archimedes_size", "validation.defaults",
        "validation.body_models"]
    # the studies behind the explanations of misses are results too (the size study has no
    # quick form: the quick run leaves it out)
    assert {"validation._dam_break_sensitivity", "validation._archimedes_size"} <= set(full)
    assert "validation._archimedes_size" not in mods
    quick = {c[1]: c for c in report.commands(True, ROOT / "x", jobs=2)}
    assert quick["validation"][quick["validation"].index("--jobs") + 1] == "2"
    study = quick["validation.body_models"]  # measures the validation's runs of its scenes
    assert study[study.index("--runs-from") + 1] == str(ROOT / "x" / "validation" / "runs")
    assert "--jobs" not in full and all("--jobs" not in c for c in report.commands(False, None))


def test_readme_is_a_manual_without_typed_results():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 220
    assert not re.findall(r"\b[0-9a-f]{7,40}\b", text), "commit hashes in the README"
    assert "../shared" not in text and "issue" not in text.lower()
    for target in re.findall(r"\]\(([^)#]+)\)", text):
        if "://" not in target:
            assert (ROOT / target).exists(), target


def test_method_profile_table_matches_the_profiles():
    from telesph import profiles

    rows = re.findall(r"^\| `([a-z_.]+)` \| `([^`]+)` \| `([^`]+)` \|",
                      (DOCS / "method.md").read_text(), flags=re.M)
    assert {k for k, _, _ in rows} == set(profiles.PROFILES["paper"])
    for key, ours, paper in rows:
        assert json.loads(ours) == profiles.default_of(key), key
        assert json.loads(paper) == profiles.PROFILES["paper"][key], key


def test_every_miss_of_the_committed_validation_has_its_reason():
    from validation import miss_reason

    summary = json.loads((ROOT / "validation" / "output" / "summary.json").read_text())
    unexplained = [f"{c['case']}: {c['metric']}" for c in summary["checks"]
                   if not c["passed"] and miss_reason(c["case"], c["metric"]) is None]
    assert not unexplained, unexplained
