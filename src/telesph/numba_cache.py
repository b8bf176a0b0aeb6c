"""Point numba's on-disk cache at a folder keyed by the package's source.

numba checks a cached kernel against the timestamp of the file that defines
it only, not of the files whose ``inline="always"`` functions it compiled in:
editing ``kernels.py`` would leave ``fluid.density`` running the old kernel
from its cache. Keying the cache folder by a hash of every source file of
the package makes any edit start a fresh cache. The folder is
``$NUMBA_CACHE_DIR`` (or ``$XDG_CACHE_HOME``/``~/.cache``) ``/telesph/<hash>``;
the few newest are kept, older ones removed.
"""

from __future__ import annotations

import hashlib
import os
import shutil
from pathlib import Path

import numba

KEEP = 4  # cache folders of other source versions kept (e.g. a second checkout)


def source_hash(package_dir: Path) -> str:
    """Hex digest (16 characters) of every ``.py`` file under ``package_dir``."""
    digest = hashlib.sha256()
    for path in sorted(package_dir.rglob("*.py")):
        digest.update(path.relative_to(package_dir).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def configure(package_dir: Path) -> Path:
    """Set ``numba.config.CACHE_DIR`` for this source version; returns the folder."""
    base = (os.environ.get("NUMBA_CACHE_DIR") or os.environ.get("XDG_CACHE_HOME")
            or os.path.expanduser("~/.cache"))
    root = Path(base) / "telesph"
    folder = root / source_hash(package_dir)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        os.utime(folder)
        others = sorted((p for p in root.iterdir() if p.is_dir() and p != folder),
                        key=lambda p: p.stat().st_mtime, reverse=True)
        for old in others[KEEP:]:
            shutil.rmtree(old, ignore_errors=True)
    except OSError:
        return Path(numba.config.CACHE_DIR or "")  # read-only home: numba's default place
    numba.config.CACHE_DIR = str(folder)
    return folder


CACHE_DIR = configure(Path(__file__).resolve().parent)
