"""Parquet results of a sweep: atomic writes with run metadata, and readers returning pandas.

A results directory holds

- ``plan.parquet``: one row per job (id, groups, every parameter);
- ``parts/``: the results of each finished batch, ``metrics-<n>.parquet`` and (when PSDs are
  stored) ``psd-<n>.parquet``, written as batches finish; they make a sweep resumable;
- ``metrics.parquet``: one row per job, the plan's columns plus ``status``, ``error`` and every
  measure (written when every job is done);
- ``psd.parquet``: ``job_id``, ``channel``, ``frequency_hz``, ``psd`` (when asked for);
- ``design.parquet`` (sweeps with a ``[design]``): one row per design point in SALib's order,
  ``group``, ``design_index``, ``job_id`` and the sampled factor values;
- ``sensitivity/``: the indices written by ``sweep sensitivity`` (Parquet, CSV, figures).

Run metadata (package and model version, spec text, host, timings) is stored as JSON under the
key ``truckride_sweep`` of each file's Parquet schema metadata; `read_metadata` returns it.
"""

from __future__ import annotations

import json
import os
import platform
import socket
from pathlib import Path
from typing import Any

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from truckride_sweep import MODEL_VERSION, __version__

METADATA_KEY = b"truckride_sweep"
PLAN_FILE = "plan.parquet"
METRICS_FILE = "metrics.parquet"
PSD_FILE = "psd.parquet"
DESIGN_FILE = "design.parquet"
PARTS_DIR = "parts"


def base_metadata() -> dict[str, Any]:
    """Package and model version, host and Python, common to every file written."""
    import numpy

    return {
        "package": "truckride-sweep",
        "package_version": __version__,
        "model_version": MODEL_VERSION,
        "host": socket.gethostname(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "numpy": numpy.__version__,
    }


def with_metadata(table: pa.Table, metadata: dict[str, Any] | None) -> pa.Table:
    """Return `table` with `metadata` (JSON-serialisable) stored in its schema metadata."""
    if not metadata:
        return table
    existing = dict(table.schema.metadata or {})
    existing[METADATA_KEY] = json.dumps(metadata, sort_keys=True, default=str).encode()
    return table.replace_schema_metadata(existing)


def write_table(
    table: pa.Table | pd.DataFrame, path: str | Path, metadata: dict[str, Any] | None = None
) -> Path:
    """Write a Parquet file atomically (temporary file in the same directory, then rename).

    A reader, or a process killed mid-write, therefore sees either the old file or the
    complete new one, never a partial file.
    """
    if isinstance(table, pd.DataFrame):
        table = pa.Table.from_pandas(table, preserve_index=False)
    table = with_metadata(table, metadata)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        pq.write_table(table, tmp)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def read_metadata(path: str | Path) -> dict[str, Any]:
    """Run metadata stored in a Parquet file by `write_table` (empty dict if none)."""
    meta = pq.read_schema(path).metadata or {}
    raw = meta.get(METADATA_KEY)
    return json.loads(raw) if raw else {}


def _resolve(path: str | Path, default_name: str) -> Path:
    p = Path(path)
    return p / default_name if p.is_dir() else p


def read_metrics(path: str | Path) -> pd.DataFrame:
    """Metrics table of a sweep (a results directory or the ``metrics.parquet`` file)."""
    p = _resolve(path, METRICS_FILE)
    if not p.is_file():
        from truckride_sweep.errors import InputError

        raise InputError(f"{p} not found; run the sweep first (sweep run SPEC --out DIR).")
    return pq.read_table(p).to_pandas()


def read_plan(path: str | Path) -> pd.DataFrame:
    """Plan table of a sweep (a results directory or the ``plan.parquet`` file)."""
    return pq.read_table(_resolve(path, PLAN_FILE)).to_pandas()


def read_design(path: str | Path) -> pd.DataFrame | None:
    """Design table of a sweep (a results directory or the file); None if it has no design."""
    p = _resolve(path, DESIGN_FILE)
    return pq.read_table(p).to_pandas() if p.is_file() else None


def read_psd(path: str | Path, job_ids: list[str] | None = None) -> pd.DataFrame:
    """PSD table of a sweep, optionally only for some jobs (read with a row filter)."""
    p = _resolve(path, PSD_FILE)
    filters = [("job_id", "in", list(job_ids))] if job_ids is not None else None
    return pq.read_table(p, filters=filters).to_pandas()
