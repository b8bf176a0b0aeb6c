"""The commit stamp: -dirty for edited code, not for rewritten results under output/."""

import shutil
import subprocess

import pytest

from telesph.provenance import git_commit


@pytest.mark.skipif(shutil.which("git") is None, reason="needs git")
def test_dirty_flag_ignores_output_folders(tmp_path):
    def git(*args):
        subprocess.run(["git", *args], cwd=tmp_path, check=True, capture_output=True)

    git("init", "-q")
    (tmp_path / "code.py").write_text("x = 1\n")
    (tmp_path / "study" / "output").mkdir(parents=True)
    (tmp_path / "study" / "output" / "result.csv").write_text("1\n")
    git("add", ".")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "init")
    clean = git_commit(tmp_path)
    assert clean is not None and len(clean) == 40
    (tmp_path / "study" / "output" / "result.csv").write_text("2\n")
    assert git_commit(tmp_path / "study") == clean  # a rewritten result is not a code change
    (tmp_path / "code.py").write_text("x = 2\n")
    assert git_commit(tmp_path / "study") == clean + "-dirty"


def test_record_has_the_provenance_keys():
    from telesph.provenance import record

    r = record()
    assert set(r) == {"commit", "machine", "versions", "created_utc"}
    assert r["created_utc"].endswith("Z") and r["versions"]["python"]
    assert r["machine"]["cpu_count"] >= 1


def test_write_json_is_atomic_and_numpy_safe(tmp_path):
    import json

    import numpy as np

    from telesph.provenance import write_json

    path = tmp_path / "new" / "r.json"  # the folder is made
    assert write_json(path, {"a": np.float64(0.5), "n": np.int64(3), "ok": np.bool_(True),
                             "v": np.arange(3), "p": tmp_path}) == path
    text = path.read_text()
    assert text.endswith("}\n") and text.startswith('{\n  "a"')  # indent 2
    assert json.loads(text) == {"a": 0.5, "n": 3, "ok": True, "v": [0, 1, 2],
                                "p": str(tmp_path)}
    with pytest.raises(TypeError):
        write_json(path, {"bad": object()})
    assert json.loads(path.read_text())["n"] == 3  # a failed write leaves the old file
    assert sorted(p.name for p in path.parent.iterdir()) == ["r.json"]  # and no temporary


def test_atomic_write_keeps_the_old_file_on_failure(tmp_path):
    import os

    from telesph import output, provenance

    assert output.atomic_write is provenance.atomic_write  # one implementation
    path = tmp_path / "frame.vtu"
    seen = []

    def write(tmp):
        seen.append(tmp)
        tmp.write_text("new")

    provenance.atomic_write(path, lambda tmp: tmp.write_text("old"))
    provenance.atomic_write(path, write)
    assert path.read_text() == "new"
    assert seen[0].parent == path.parent and seen[0].name.endswith(".vtu")  # same folder
    umask = os.umask(0)
    os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask  # not mkstemp's 0600

    def fail(tmp):
        tmp.write_text("partial")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        provenance.atomic_write(path, fail)
    assert path.read_text() == "new" and [p.name for p in tmp_path.iterdir()] == ["frame.vtu"]


def test_study_helpers_use_the_one_implementation(tmp_path):
    import json
    import sys
    from pathlib import Path

    root = str(Path(__file__).resolve().parent.parent)  # the studies are folders, not installed
    if root not in sys.path:
        sys.path.insert(0, root)

    from benchmarks import common as bench
    from paper_figures import common as figs
    from telesph import provenance
    from validation import common as val

    assert val.write_json is provenance.write_json is bench.write_json
    assert bench.atomic_path is provenance.atomic_path
    assert set(val.provenance_block()) == set(provenance.record())
    meta = bench.metadata("x", 1, {"k": 1}, True)
    assert set(provenance.record()) <= set(meta)
    assert {"study", "quick", "source_sha256", "source_changed", "threads", "load_average",
            "parameters"} <= set(meta)
    figs.write_provenance(tmp_path / "p.json", {"n": 2})
    data = json.loads((tmp_path / "p.json").read_text())
    assert list(data) == ["commit", "machine", "versions", "created_utc", "n"]
    figs.write_csv(tmp_path / "s.csv", {"t": [0.0, 1.0]}, header="series")
    assert figs.read_csv(tmp_path / "s.csv")["t"].tolist() == [0.0, 1.0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.json", "s.csv"]
