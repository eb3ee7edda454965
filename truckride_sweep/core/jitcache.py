"""Numba's disk cache kept in step with the package's numba sources.

Numba reuses a cached function while the file that defines it keeps its time stamp and size;
it does not look at the other modules whose jitted functions that function inlines or calls.
The time loop (`model.kernel`) inlines the stream helpers, the filters, the contact search, the
excitations and the vector lanes of four other files: after an update that changed one of them
only (a ``git pull`` into an editable install), numba would load a kernel compiled from the old
helpers, with the old accumulator layout, and give wrong numbers without a word. So each module
with cached jitted functions calls `refresh_cache_of` once, after defining them: the first
call for a cache folder compares a hash of every numba source of the package with the one
stored there, and if they differ removes that folder's compiled files, so that numba compiles
afresh (once, as on a new install). Anything unexpected (a read-only folder) leaves numba's own
behaviour in place.
"""

from __future__ import annotations

import hashlib
import re
from functools import lru_cache
from pathlib import Path

from filelock import FileLock

from truckride_sweep.core.atomic import write_text

__all__ = ["STAMP_NAME", "numba_sources", "refresh", "refresh_cache_of", "sources_stamp"]

#: File in a numba cache folder holding the `sources_stamp` its compiled files were made from.
STAMP_NAME = "truckride-sweep.sources"
_PACKAGE = Path(__file__).resolve().parents[1]
#: What marks a source file as numba code: an import of numba or of its code generator (a
#: statement, not the words in a comment).
_IMPORTS = re.compile(rb"^\s*(from|import) (numba|llvmlite)\b", re.M)
_refreshed: set[Path] = set()


def numba_sources(package_dir: Path = _PACKAGE) -> list[Path]:
    """The package's Python files that contain numba code, sorted."""
    return sorted(p for p in package_dir.rglob("*.py") if _IMPORTS.search(p.read_bytes()))


@lru_cache(maxsize=8)
def sources_stamp(package_dir: Path = _PACKAGE) -> str:
    """SHA-256 of the relative paths and contents of `numba_sources` (hex; once per process
    and folder)."""
    h = hashlib.sha256()
    for p in numba_sources(package_dir):
        h.update(p.relative_to(package_dir).as_posix().encode())
        h.update(b"\0")
        h.update(p.read_bytes())
    return h.hexdigest()


def refresh(cache_dir: Path, stamp: str) -> bool:
    """Remove numba's compiled files (``*.nbi``, ``*.nbc``) in `cache_dir` unless it holds
    `stamp`, then record `stamp` there; one process at a time. Returns whether files were
    removed. A folder that is missing or cannot be written is left alone."""
    cache_dir = Path(cache_dir)
    if not cache_dir.is_dir():
        return False
    stamp_file = cache_dir / STAMP_NAME
    try:
        with FileLock(str(stamp_file) + ".lock"):
            if stamp_file.is_file() and stamp_file.read_text() == stamp:
                return False
            removed = False
            for f in (*cache_dir.glob("*.nbi"), *cache_dir.glob("*.nbc")):
                f.unlink(missing_ok=True)
                removed = True
            write_text(stamp_file, stamp)
            return removed
    except OSError:
        return False


def refresh_cache_of(dispatcher) -> None:
    """`refresh` the cache folder of a ``cache=True`` jitted function for the package's
    current sources (once per folder and process; call it right after the module's jitted
    functions are defined, before any is called)."""
    from numba.core.caching import FunctionCache

    try:
        cache_dir = Path(FunctionCache(dispatcher.py_func).cache_path)
    except Exception:  # noqa: BLE001 - no usable cache folder: numba caches nothing there
        return
    if cache_dir in _refreshed:
        return
    _refreshed.add(cache_dir)
    refresh(cache_dir, sources_stamp())
