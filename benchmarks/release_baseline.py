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
# bench_kernel.CASE on the road the parent saved, best thread CPU time of each tire model.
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
out = {"n_steps": span.n_steps}
for name in ("footprint", "point"):
    # record_every = n_steps: two records, as close to "nothing recorded" as it allows.
    args = (z, road.spacing_m, aux, pack_vehicle(truck), exc, span.speed_ms, span.x0_m,
            span.dt_s, span.n_steps, span.n_steps, kernel.TIRE_MODELS[name], np.zeros(8))
    kernel.integrate(*args)
    best = float("inf")
    for _ in range(spec["repeats"]):
        t0 = time.thread_time()
        kernel.integrate(*args)
        best = min(best, time.thread_time() - t0)
    out[name] = best / span.n_steps * 1e6
print(json.dumps(out))
"""


def release_cost(road, case: dict, duration_s: float, repeats: int) -> dict:
    """The release kernel's cost per RK4 step on this machine, and the machine factor.

    Parameters
    ----------
    road : RoadProfile
        The benchmark's road (its elevations are handed to the release code as they are).
    case : dict
        Speed, step and two-axle excitations (``bench_kernel.CASE``).
    duration_s : float
        Metric duration of the job (3 s of run-in are added, as in the benchmark).
    repeats : int
        Timed runs of each tire model; the best is kept.

    Returns
    -------
    dict
        ``us_per_step`` and ``machine_factor`` per tire model (this machine's cost over the
        reference machine's), or ``unavailable`` with the reason.
    """
    with tempfile.TemporaryDirectory() as tmp:
        tmp_path = Path(tmp)
        archive = tmp_path / "release.tar"
        try:
            subprocess.run(["git", "-C", str(ROOT), "archive", "--format=tar", "-o",
                            str(archive), RELEASE_COMMIT, "truckride_sweep"],
                           check=True, capture_output=True)
        except (OSError, subprocess.CalledProcessError) as exc:
            return {"unavailable": f"the release commit {RELEASE_COMMIT[:7]} is not in this "
                                   f"checkout's history ({exc})"}
        with tarfile.open(archive) as tar:
            tar.extractall(tmp_path / "src", filter="data")
        np.save(tmp_path / "road.npy", np.asarray(road.elevation_m, dtype=np.float64))
        spec = {"road": str(tmp_path / "road.npy"), "spacing_m": road.spacing_m,
                "case": case, "duration_s": duration_s, "repeats": repeats}
        # The release package alone on the path, with a numba cache of its own: neither
        # today's package nor its cache can be picked up.
        env = {**os.environ, "PYTHONPATH": str(tmp_path / "src"),
               "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
        res = subprocess.run([sys.executable, "-c", _SNIPPET, json.dumps(spec)], env=env,
                             capture_output=True, text=True, cwd=tmp)
        if res.returncode != 0:
            last = (res.stderr.strip().splitlines() or ["no output"])[-1]
            return {"unavailable": f"the release kernel did not run: {last}"}
        got = json.loads(res.stdout.strip().splitlines()[-1])
    out: dict = {"commit": RELEASE_COMMIT, "n_steps": got["n_steps"]}
    for name, ref in REFERENCE_US_PER_STEP.items():
        out[name] = {"us_per_step": got[name], "reference_us_per_step": ref,
                     "machine_factor": got[name] / ref}
    return out
