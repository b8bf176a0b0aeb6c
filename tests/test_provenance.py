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
