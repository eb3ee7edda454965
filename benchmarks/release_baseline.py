"""The release two-axle kernel, run side by side with today's general kernel (issues 14, 15).

Issue 14 asks that the general kernel be "no slower than today's kernel (0.25 us per RK4
step, allow 10 %)": the thesis truck's cost in the release kernel of commit `RELEASE_COMMIT`
(the last with the hand-written four-coordinate kernel, state in scalars, no streamed
measures), measured on the machine of ``benchmarks/results/reference.json`` (2026-12-14).
Machines differ several-fold, so an absolute figure from another machine says little; this
module takes the release package out of the repository's own history (``git archive``, no
copied code), runs its kernel on the same case in a fresh process, and gives

- the release kernel's cost per step on this machine, beside today's kernel (the issue's
  "no slower than today's kernel" as a ratio measured in one run), and
- the machine factor: this cost over the reference machine's, by which the issues' absolute
  targets (0.275, 0.8, 0.6 us per step) translate to this machine.

When the history is not available (a shallow clone, no git) the figures are omitted with the
reason.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

#: The release commit: the two-axle kernel the 0.25 us figure of issue 14 was taken with.
RELEASE_COMMIT = "f76c99f1d636512d3367f5bae2b29d9dd7844d57"
#: The release kernel's cost per RK4 step on the reference machine (foot-print, point; us):
#: ``benchmarks/results/reference.json``, kernel.footprint / kernel.point, 2026-12-14.
REFERENCE_US_PER_STEP = {"footprint": 0.2512791212266717, "point": 0.052998545442912444}

# Runs inside the release package (its own modules, its own numba cache): the case of
# bench_kernel.CASE on the road the parent saved. It compiles both tire models, prints
# "ready" and the number of steps, then for each line "footprint" or "point" on its stdin
# runs that kernel once and prints the thread CPU time it took (the parent interleaves these
# calls with today's kernel).
_SNIPPET = """
import json, sys, time
import numpy as np
from truckride_sweep.model import kernel
from truckride_sweep.model.contact import road_tables
from truckride_sweep.model.excitations import pack_excitations
from truckride_sweep.model.simulate import pack_vehicle, prepare_road, validate_run
from truckride_sweep.model.vehicle import get_preset
from truckride_sweep.roads.profile import RoadProfile

spec = json.loads(sys.argv[1])
road = RoadProfile("medium", spec["spacing_m"], np.load(spec["road"]))
truck = get_preset()
case = spec["case"]
span = validate_run(truck, road, speed_kmh=case["speed_kmh"], dt_s=case["dt_s"],
                    duration_s=spec["duration_s"], run_in_s=3.0)
z = prepare_road(road.elevation_m, road.spacing_m, 20.0)
aux = road_tables(z, truck.wheel_radius_m, road.spacing_m)
exc = pack_excitations(truck.wheel_radius_m,
                       {k: v for k, v in case.items() if k not in ("speed_kmh", "dt_s")})
calls = {}
for name in ("footprint", "point"):
    # record_every = n_steps: two records, as close to "nothing recorded" as it allows.
    calls[name] = (z, road.spacing_m, aux, pack_vehicle(truck), exc, span.speed_ms,
                   span.x0_m, span.dt_s, span.n_steps, span.n_steps,
                   kernel.TIRE_MODELS[name], np.zeros(8))
    kernel.integrate(*calls[name])
print("ready", span.n_steps, flush=True)
for line in sys.stdin:
    args = calls[line.strip()]
    t0 = time.thread_time()
    kernel.integrate(*args)
    print(time.thread_time() - t0, flush=True)
"""


class ReleaseKernel:
    """The release kernel in a process of its own, timed on request (a context manager).

    ``with ReleaseKernel(road, case, duration_s) as rel:`` extracts the release package from
    the repository's history, starts it on the case and compiles it; ``rel.time(name)`` (name
    "footprint" or "point") runs it once and returns its thread CPU time in seconds, so that a
    caller can time it in turn with today's kernel under the same load. ``rel.unavailable``
    holds the reason when it could not start (then ``time`` must not be called).
    """

    def __init__(self, road, case: dict, duration_s: float):
        self.road, self.case, self.duration_s = road, case, duration_s
        self.unavailable: str | None = None
        self.n_steps = 0
        self._proc = None
        self._tmp = None
        self._affinity = None

    def __enter__(self) -> ReleaseKernel:
        self._tmp = tempfile.TemporaryDirectory()
        if hasattr(os, "sched_setaffinity"):
            # Both processes on one core (the release process inherits it): each call then
            # runs on the core the other has just kept busy, not on an idle core still
            # raising its clock, which would favour whichever kernel runs in the busy process.
            self._affinity = os.sched_getaffinity(0)
            os.sched_setaffinity(0, {min(self._affinity)})
        tmp_path = Path(self._tmp.name)
        archive = tmp_path / "release.tar"
        try:
            subprocess.run(["git", "-C", str(ROOT), "archive", "--format=tar", "-o",
                            str(archive), RELEASE_COMMIT, "truckride_sweep"],
                           check=True, capture_output=True)
        except (OSError, subprocess.CalledProcessError) as exc:
            self.unavailable = (f"the release commit {RELEASE_COMMIT[:7]} is not in this "
                                f"checkout's history ({exc})")
            return self
        with tarfile.open(archive) as tar:
            tar.extractall(tmp_path / "src", filter="data")
        np.save(tmp_path / "road.npy", np.asarray(self.road.elevation_m, dtype=np.float64))
        spec = {"road": str(tmp_path / "road.npy"), "spacing_m": self.road.spacing_m,
                "case": self.case, "duration_s": self.duration_s}
        # The release package alone on the path, with a numba cache of its own: neither
        # today's package nor its cache can be picked up.
        env = {**os.environ, "PYTHONPATH": str(tmp_path / "src"),
               "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
        self._proc = subprocess.Popen(
            [sys.executable, "-c", _SNIPPET, json.dumps(spec)], env=env, cwd=tmp_path,
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        first = self._proc.stdout.readline().split()
        if not first or first[0] != "ready":
            err = self._proc.stderr.read().strip().splitlines() or ["no output"]
            self.unavailable = f"the release kernel did not run: {err[-1]}"
        else:
            self.n_steps = int(first[1])
        return self

    def time(self, name: str) -> float:
        """Thread CPU seconds of one run of the release kernel with tire model `name`."""
        self._proc.stdin.write(name + "\n")
        self._proc.stdin.flush()
        return float(self._proc.stdout.readline())

    def __exit__(self, *exc) -> None:
        if self._affinity is not None:
            os.sched_setaffinity(0, self._affinity)
        if self._proc is not None:
            self._proc.stdin.close()
            self._proc.wait(timeout=60)
            self._proc.stdout.close()
            self._proc.stderr.close()
        self._tmp.cleanup()


def release_cost(rel: ReleaseKernel, repeats: int) -> dict:
    """The release kernel's cost per RK4 step on this machine, and the machine factor.

    Parameters
    ----------
    rel : ReleaseKernel
        The release kernel, started (inside its ``with`` block) on the benchmark's case.
    repeats : int
        Timed runs of each tire model; the best is kept.

    Returns
    -------
    dict
        ``us_per_step`` and ``machine_factor`` per tire model (this machine's cost over the
        reference machine's), or ``unavailable`` with the reason.
    """
    if rel.unavailable:
        return {"unavailable": rel.unavailable}
    out: dict = {"commit": RELEASE_COMMIT, "n_steps": rel.n_steps}
    for name, ref in REFERENCE_US_PER_STEP.items():
        us = min(rel.time(name) for _ in range(repeats)) / rel.n_steps * 1e6
        out[name] = {"us_per_step": us, "reference_us_per_step": ref,
                     "machine_factor": us / ref}
    return out
