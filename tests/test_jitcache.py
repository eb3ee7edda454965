"""Numba's disk cache follows the package's numba sources (core/jitcache.py): numba checks only
the time stamp of the file that defines a cached function, not of the helpers it inlines."""

import re
from pathlib import Path

from numba.core.caching import FunctionCache

from truckride_sweep.core import jitcache

PACKAGE = Path(jitcache.__file__).resolve().parents[1]


def _cache_folder(tmp_path: Path) -> Path:
    d = tmp_path / "__pycache__"
    d.mkdir()
    for name in ("kernel.integrate-409.py311.nbi", "kernel.integrate-409.py311.1.nbc",
                 "stream._fold-118.py311.nbi", "kernel.cpython-311.pyc"):
        (d / name).write_text("x")
    return d


def test_a_changed_stamp_removes_the_compiled_files_only(tmp_path):
    """A folder compiled from other sources loses its .nbi/.nbc files (the .pyc stays) and
    gets the new stamp; a second call with that stamp removes nothing."""
    d = _cache_folder(tmp_path)
    (d / jitcache.STAMP_NAME).write_text("old")
    assert jitcache.refresh(d, "new") is True
    assert sorted(p.name for p in d.iterdir() if not p.name.endswith(".lock")) == [
        "kernel.cpython-311.pyc", jitcache.STAMP_NAME]
    assert (d / jitcache.STAMP_NAME).read_text() == "new"
    (d / "kernel.integrate-409.py311.nbi").write_text("compiled from the new sources")
    assert jitcache.refresh(d, "new") is False
    assert (d / "kernel.integrate-409.py311.nbi").is_file()


def test_a_folder_without_a_stamp_is_refreshed_and_a_missing_one_left_alone(tmp_path):
    d = _cache_folder(tmp_path)
    assert jitcache.refresh(d, "s") is True  # compiled before stamps existed: unknown sources
    assert not list(d.glob("*.nb?"))
    assert jitcache.refresh(tmp_path / "absent", "s") is False


def test_the_stamp_covers_numba_sources_only(tmp_path):
    """A tree with a numba module, a module using llvmlite and a plain one (naming numba in
    a comment): changing either of the first two changes the stamp, the plain one not."""
    (tmp_path / "sub").mkdir()
    kernel = tmp_path / "sub" / "kernel.py"
    lanes = tmp_path / "lanes.py"
    plain = tmp_path / "plan.py"
    kernel.write_text("from numba import njit\n")
    lanes.write_text("from llvmlite import ir\n")
    plain.write_text("import json  # as loaded from numba's cache: words, not an import\n")
    assert jitcache.numba_sources(tmp_path) == sorted([kernel, lanes])
    stamps = [jitcache.sources_stamp.__wrapped__(tmp_path)]
    plain.write_text("import json  # edited\n")
    stamps.append(jitcache.sources_stamp.__wrapped__(tmp_path))
    kernel.write_text("from numba import njit  # edited\n")
    stamps.append(jitcache.sources_stamp.__wrapped__(tmp_path))
    lanes.write_text("from llvmlite import ir  # edited\n")
    stamps.append(jitcache.sources_stamp.__wrapped__(tmp_path))
    assert stamps[0] == stamps[1] and len(set(stamps)) == 3


def test_every_module_with_cached_jitted_code_refreshes_its_folder():
    """Each package module that defines a cache=True jitted function calls refresh_cache_of,
    and the inlined helpers' modules are among the stamp's sources."""
    decorated = re.compile(r"^\s*(@njit\(|.*numba\.njit\()[^\n]*cache=True", re.M)
    with_cache = [p for p in PACKAGE.rglob("*.py") if decorated.search(p.read_text())]
    assert {p.name for p in with_cache} >= {"kernel.py", "stream.py", "filters.py",
                                            "contact.py", "excitations.py"}
    for p in with_cache:
        assert "refresh_cache_of(" in p.read_text(), p
    sources = {p.relative_to(PACKAGE).as_posix() for p in jitcache.numba_sources()}
    assert {"core/lanes.py", "core/pointers.py", "measures/stream.py", "measures/filters.py",
            "model/contact.py", "model/excitations.py", "model/kernel.py"} <= sources
    assert "sweep/plan.py" not in sources


def test_the_kernels_folder_holds_the_current_stamp():
    from truckride_sweep.model import kernel

    folder = Path(FunctionCache(kernel.integrate.py_func).cache_path)
    assert (folder / jitcache.STAMP_NAME).read_text() == jitcache.sources_stamp()
