"""The numba cache folder follows the package source (stale inlined kernels are a real bug)."""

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
    assert Path(numba.config.CACHE_DIR).name == numba_cache.source_hash(here)
