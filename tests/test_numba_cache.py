"""The numba cache folder follows the package source and compile flags (stale inlined kernels,
and bounds-checked kernels loaded by a normal run, are real bugs); import writes nothing."""

import os
import subprocess
import sys
import time
from pathlib import Path

import numba

import telesph
from telesph import numba_cache


def test_cache_folder_is_keyed_by_every_source_file(tmp_path):
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "a.py").write_text("x = 1\n")
    (pkg / "b.py").write_text("y = 2\n")
    before = numba_cache.source_hash(pkg)
    (pkg / "b.py").write_text("y = 3\n")  # an edit in a file other kernels inline from
    assert numba_cache.source_hash(pkg) != before


def test_numba_uses_the_folder_of_this_source():
    here = Path(telesph.__file__).resolve().parent
    assert Path(numba.config.CACHE_DIR).name == (numba_cache.source_hash(here)
                                                 + numba_cache.flags_suffix())


def _folder_in_fresh_process(root: Path, **env) -> str:
    code = "import numba, telesph; print(numba.config.CACHE_DIR)"
    full = {**os.environ, "NUMBA_CACHE_DIR": str(root), **env}
    if "NUMBA_BOUNDSCHECK" not in env:
        full.pop("NUMBA_BOUNDSCHECK", None)
    r = subprocess.run([sys.executable, "-c", code], env=full, capture_output=True, text=True,
                       check=True)
    return r.stdout.strip()


def test_bounds_checked_kernels_get_their_own_folder(tmp_path):
    plain = _folder_in_fresh_process(tmp_path)
    checked = _folder_in_fresh_process(tmp_path, NUMBA_BOUNDSCHECK="1")
    assert checked == plain + "-boundscheck"


def test_import_deletes_nothing_and_writes_no_file(tmp_path):
    root = tmp_path / "cache"
    # folders of other source versions, e.g. another checkout's, possibly in use right now
    others = [root / "telesph" / f"{k:016x}" for k in range(8)]
    for i, folder in enumerate(others):
        folder.mkdir(parents=True)
        (folder / "kernel.nbi").write_text("x")
        old = time.time() - 86400 * (100 + i)
        os.utime(folder / "kernel.nbi", (old, old))
        os.utime(folder, (old, old))
    before = {p: p.stat().st_mtime for p in root.rglob("*")}
    folder = Path(_folder_in_fresh_process(root))
    after = {p: p.stat().st_mtime for p in root.rglob("*")}
    assert set(before) <= set(after)  # nothing removed
    assert all(after[p] == t for p, t in before.items() if p.is_file())  # nor rewritten
    new = set(after) - set(before)
    # numba's cache locator makes the (empty) folders of this version; no file is written
    assert all(p.is_dir() and (p == folder or folder in p.parents or p in folder.parents)
               for p in new)


def test_prune_removes_only_old_folders_of_other_versions(tmp_path, monkeypatch):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    root = tmp_path / "telesph"
    old, recent = root / "old0", root / "recent0"
    for folder in (old, recent):
        folder.mkdir(parents=True)
        (folder / "k.nbi").write_text("x")
    t = time.time() - 86400 * 40
    os.utime(old / "k.nbi", (t, t))
    os.utime(old, (t, t))
    assert numba_cache.prune(30, dry_run=True) == [old] and old.exists()
    assert numba_cache.prune(30) == [old]
    assert not old.exists() and recent.exists()
