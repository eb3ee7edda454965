"""Shared fixtures: the thesis's Chapter 4 study (sweeps/thesis.toml and its eight groups) run
once per session with a short window, for the summary and report tests."""

from __future__ import annotations

import os
import re
import shutil
import tempfile
from pathlib import Path

import pytest

# The kernels specialised to a vehicle structure (model/specialise.py) are generated and
# compiled in a folder of this session, not in the user's cache: the tests see them compile
# from nothing, and leave nothing behind in the home folder.
os.environ.setdefault("TRUCKRIDE_KERNEL_CACHE", tempfile.mkdtemp(prefix="truckride-kernels-"))

from truckride_sweep.sweep.execute import run_sweep
from truckride_sweep.sweep.plan import make_plan
from truckride_sweep.sweep.spec import load_spec

REPO = Path(__file__).resolve().parents[1]
#: The short window of the thesis study in the tests: every group, axis, road and PSD of the
#: real study, with 2 s windows after a 0.5 s run-in instead of the whole roads.
SHORT = "run_in_s = 0.5\nduration_s = 2.0"


def short_thesis_specs(folder: Path) -> Path:
    """Copy sweeps/thesis.toml and the specs it includes into `folder` with `SHORT` windows;
    return the copy of thesis.toml."""
    top = REPO / "sweeps" / "thesis.toml"
    shutil.copy(top, folder / top.name)
    for name in re.findall(r'"([\w.-]+\.toml)"', top.read_text()):
        text = (REPO / "sweeps" / name).read_text()
        short, n = re.subn(r"(?m)^run_in_s = .*$", SHORT, text)
        assert n == 1, name
        (folder / name).write_text(short)
    return folder / top.name


@pytest.fixture(scope="session")
def thesis_short(tmp_path_factory) -> Path:
    """Results directory of the short thesis study (98 jobs with PSDs)."""
    specs = tmp_path_factory.mktemp("thesis-specs")
    out = tmp_path_factory.mktemp("thesis-results")
    run_sweep(make_plan(load_spec(short_thesis_specs(specs))), out, n_jobs=2, progress=False)
    return out
