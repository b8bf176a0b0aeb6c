"""No committed file holds an absolute path of the machine that made it.

Every tracked file (``git ls-files``: results, code, docs) is scanned for a path under the
usual roots of checkouts, temporary folders and homes (work, tmp, home, root, Users, ...)
or on a Windows drive; results record their paths with
:func:`telesph.provenance.relative_to_repo` (relative to the repository root, else to the
results file's folder, else the name alone). System paths a program needs (the
``/proc`` files, a system library) are not looked for.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from refcodes.common import recorded_argv
from telesph.provenance import REPO_ROOT, relative_to_repo, repo_root

ROOT = Path(__file__).resolve().parent.parent
S, D = "/", "C:"  # the synthetic paths below are built from them: this file passes its scan

# a root folder after a start, a quote, a space, ":" (a path list), "=" ...: not "../tmp/"
UNIX = rb"(?<![\w.~-])/(?:work|tmp|home|root|Users|mnt|private/var|var/folders)/"
# a drive letter, one or two (JSON) backslashes or a slash, a name: not "s/m:\n", "ING:\n"
WINDOWS = rb"(?<![\w/\\])[A-Z]:(?:\\\\?|/)(?=[A-Za-z])"
TEXT_PATTERN = re.compile(UNIX + b"|" + WINDOWS)
BINARY_PATTERN = re.compile(UNIX)  # in compressed bytes a 3-byte drive pattern is chance


def absolute_paths(data: bytes, binary: bool = False) -> list[tuple[int, str]]:
    """(line number, line) of every line of ``data`` that holds an absolute path."""
    pattern = BINARY_PATTERN if binary else TEXT_PATTERN
    if not pattern.search(data):
        return []
    return [(n, line.decode("utf-8", "replace").strip()[:160])
            for n, line in enumerate(data.split(b"\n"), 1) if pattern.search(line)]


def tracked_files(root: Path) -> list[str]:
    """The repository's tracked files (skips the test where git or the checkout is missing)."""
    if shutil.which("git") is None:
        pytest.skip("needs git")
    proc = subprocess.run(["git", "ls-files", "-z"], cwd=root, capture_output=True, timeout=60)
    if proc.returncode != 0:
        pytest.skip("not a git checkout")
    return [name for name in proc.stdout.decode().split("\0") if name]


def test_no_absolute_paths_in_tracked_files():
    hits = []
    for name in tracked_files(ROOT):
        path = ROOT / name
        if not path.is_file():  # deleted in the working tree, or a submodule
            continue
        data = path.read_bytes()
        binary = b"\0" in data[:8192]
        hits += [f"{name}:{n}: {line}" for n, line in absolute_paths(data, binary)]
    assert not hits, ("absolute paths in tracked files (record them with "
                      "telesph.provenance.relative_to_repo):\n" + "\n".join(hits))


def test_scanner_finds_absolute_paths_and_their_lines():
    text = "\n".join([
        "{",
        f'  "run_dir": "{S}work/bm/validation/output/runs/x",',  # 2
        f'  "pythonpath": "src:{S}work/run_thr",',  # 3
        '  "run_dir": "validation/output/runs/x",',
        f"--directory {S}tmp/telesph-pysph-1/out",  # 5
        f'"python": "{S}root/.pyenv/bin/python"',  # 6
        f"see {S}home/me/x and {S}Users/me/x",  # 7
        f'"scene": "{D}\\\\Users\\\\me\\\\box.toml"',  # 8, as JSON writes it
        f"{D}\\telesph\\out",  # 9
        f"file:{S}{S}{S}tmp/x",  # 10
    ]).encode()
    assert [n for n, _ in absolute_paths(text)] == [2, 3, 5, 6, 7, 8, 9, 10]
    assert absolute_paths(text)[0][1].startswith('"run_dir"')
    assert [n for n, _ in absolute_paths(text, binary=True)] == [2, 3, 5, 6, 7, 10]


def test_scanner_leaves_relative_and_system_paths():
    text = "\n".join([
        '"run_dir": "paper_figures/output/fig2/method"',
        '"pythonpath": "src:."',
        '"argv": ["--directory", "telesph-pysph-1/out"]',
        "../tmp/x and ~/tmp/x and a/tmp/b and my-tmp/x",
        "d = 10 N s/m:\\n in the paper's units",  # a caption, JSON-escaped newline
        'write_text("if TYPE_CHECKING:\\n")',
        f'"LD_PRELOAD": "{S}lib/x86_64-linux-gnu/libGLdispatch.so.0"',
        f'open("{S}proc/stat")',
        f"https:{S}{S}example.org/home/page",
    ]).encode()
    assert absolute_paths(text) == []


def test_relative_to_repo_inside_the_repository(tmp_path, monkeypatch):
    repo = tmp_path / "repo"
    (repo / "validation" / "output").mkdir(parents=True)
    run = repo / "validation" / "output" / "runs" / "a"
    assert relative_to_repo(run, root=repo) == "validation/output/runs/a"
    assert relative_to_repo(str(run), base=tmp_path / "elsewhere", root=repo) == (
        "validation/output/runs/a")  # the repository first
    assert relative_to_repo(repo, root=repo) == "."
    monkeypatch.chdir(repo / "validation")
    assert relative_to_repo("output/runs/a", root=repo) == "validation/output/runs/a"
    assert relative_to_repo("../src/x", root=repo) == "src/x"


def test_relative_to_repo_outside_the_repository(tmp_path):
    repo, out = tmp_path / "repo", tmp_path / "x"
    repo.mkdir()
    assert relative_to_repo(out / "runs" / "fig2" / "method", base=out, root=repo) == (
        "runs/fig2/method")  # relative to the results file's folder
    assert relative_to_repo(out, base=out, root=repo) == "."
    assert relative_to_repo(tmp_path / "telesph-numba-1", base=out, root=repo) == (
        "telesph-numba-1")  # neither: the name alone
    assert relative_to_repo(tmp_path / "y" / "python", root=None) == "python"
    assert not relative_to_repo(tmp_path / "a" / "b", root=repo).startswith(S)


def test_relative_to_repo_through_a_linked_folder(tmp_path):
    repo = tmp_path / "repo"
    (repo / "output").mkdir(parents=True)
    link = tmp_path / "link"
    try:
        link.symlink_to(repo, target_is_directory=True)
    except OSError:
        pytest.skip("no symbolic links here")
    assert relative_to_repo(link / "output" / "r", root=repo) == "output/r"
    assert relative_to_repo(repo / "output" / "r", root=link) == "output/r"


def test_repo_root_finds_the_checkout(tmp_path):
    repo = tmp_path / "repo"
    (repo / "src" / "pkg").mkdir(parents=True)
    (repo / ".git").write_text("gitdir: elsewhere\n")  # a worktree's .git is a file
    assert repo_root(repo / "src" / "pkg") == repo.resolve()
    if REPO_ROOT == ROOT:  # the package is this checkout's (an editable install)
        assert relative_to_repo(ROOT / "src" / "telesph" / "provenance.py") == (
            "src/telesph/provenance.py")


def test_worker_argv_records_its_temporary_folder_by_name(tmp_path):
    folder = str(tmp_path / "telesph-pysph-1")
    argv = ["--dx", "0.1", "--directory", os.path.join(folder, "out"), folder, folder + "2"]
    assert recorded_argv(argv, folder) == [
        "--dx", "0.1", "--directory", os.path.join("telesph-pysph-1", "out"),
        "telesph-pysph-1", folder + "2"]


def test_writers_record_scene_files_and_path_lists_relative(tmp_path):
    from benchmarks.throughput import _recorded
    from telesph.sweep import _scene_text

    out = tmp_path / "sweep"
    assert _scene_text("membrane_2d", out) == "membrane_2d"  # a built-in name as it is
    assert _scene_text(str(out / "box.toml"), out) == "box.toml"
    scene = ROOT / "benchmarks" / "scenes" / "extremes_box.toml"
    if REPO_ROOT == ROOT:
        assert _scene_text(str(scene), out) == "benchmarks/scenes/extremes_box.toml"
        assert _recorded(os.pathsep.join([str(ROOT / "src"), str(ROOT), ""])) == (
            os.pathsep.join(["src", ".", ""]))
    assert _recorded(None) is None
