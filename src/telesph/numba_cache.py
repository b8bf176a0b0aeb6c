"""Point numba's on-disk cache at a folder keyed by the package's source and compile flags.

numba checks a cached kernel against the timestamp of the file that defines
it only, not of the files whose ``inline="always"`` functions it compiled in:
editing ``kernels.py`` would leave ``fluid.density`` running the old kernel
from its cache. Keying the cache folder by a hash of every source file of
the package makes any edit start a fresh cache. numba's cache index does not
record the compile flags either (a kernel compiled with
``NUMBA_BOUNDSCHECK=1`` would be loaded by a run without it, and the other
way round), so the flags that change the machine code are part of the key.

The folder is ``$NUMBA_CACHE_DIR`` (or ``$XDG_CACHE_HOME``/``~/.cache``)
``/telesph/<key>``. Importing telesph only sets the path: numba creates the
folder when it first saves a kernel, and nothing is ever deleted at import
(another process, e.g. a sweep worker of another checkout, may be loading
from an older folder). :func:`prune` removes old folders on request
(``telesph cache --prune``).
"""

from __future__ import annotations

import hashlib
import os
import shutil
import time
from pathlib import Path

import numba


def source_hash(package_dir: Path) -> str:
    """Hex digest (16 characters) of every ``.py`` file under ``package_dir``."""
    digest = hashlib.sha256()
    for path in sorted(package_dir.rglob("*.py")):
        digest.update(path.relative_to(package_dir).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def flags_suffix() -> str:
    """The part of the key for compile flags that change the machine code ('' by default)."""
    cfg = numba.config
    parts = []
    if cfg.BOUNDSCHECK:
        parts.append("boundscheck")
    if int(cfg.OPT) != 3:
        parts.append(f"opt{cfg.OPT}")
    if cfg.DEBUGINFO_DEFAULT:
        parts.append("debuginfo")
    return "".join(f"-{p}" for p in parts)


def cache_root() -> Path:
    """The folder that holds one cache folder per source version and flags."""
    base = (os.environ.get("NUMBA_CACHE_DIR") or os.environ.get("XDG_CACHE_HOME")
            or os.path.expanduser("~/.cache"))
    return Path(base) / "telesph"


def configure(package_dir: Path) -> Path:
    """Set ``numba.config.CACHE_DIR`` for this source version and flags; returns the folder.

    Writes nothing: if the folder cannot be created when numba first saves a
    kernel, numba falls back to its own cache locations.
    """
    folder = cache_root() / (source_hash(package_dir) + flags_suffix())
    numba.config.CACHE_DIR = str(folder)
    return folder


def prune(older_than_days: float = 30.0, dry_run: bool = False) -> list[Path]:
    """Remove the cache folders of other source versions not written to for that long.

    The current folder is always kept. Returns the folders removed (or that
    would be, with ``dry_run``).
    """
    root = cache_root()
    if not root.is_dir():
        return []
    cutoff = time.time() - older_than_days * 86400.0
    removed = []
    for folder in sorted(p for p in root.iterdir() if p.is_dir()):
        if folder == CACHE_DIR:
            continue
        newest = max([folder.stat().st_mtime]
                     + [f.stat().st_mtime for f in folder.rglob("*") if f.is_file()])
        if newest < cutoff:
            removed.append(folder)
            if not dry_run:
                shutil.rmtree(folder, ignore_errors=True)
    return removed


CACHE_DIR = configure(Path(__file__).resolve().parent)
