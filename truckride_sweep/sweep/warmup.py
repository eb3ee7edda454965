"""Warming the kernel before a sweep. Numba compiles the time loop and the measures on their
first use (about half a minute) and keeps them in its on-disk cache; `warm_kernel` runs one tiny
simulation in the calling process, so that the workers start from a warm cache, and says so in
one line when that takes long (the cache was cold). The progress bar then starts after it.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

import numpy as np

from truckride_sweep.core.errors import SimulationError
from truckride_sweep.model.simulate import simulate
from truckride_sweep.model.specialise import mark_compiled
from truckride_sweep.model.vehicle import get_preset
from truckride_sweep.roads.profile import RoadProfile

#: The line shown when the kernel is being compiled.
COMPILE_NOTICE = "compiling the kernel once, about half a minute; later runs start at once"
#: A warm cache loads the kernel in about 0.2 s; a compilation takes tens of seconds. Waiting
#: this long before speaking separates the two even on a busy machine.
NOTICE_AFTER_S = 2.5


def tiny_run() -> None:
    """One short simulation on a flat road and its measures: every numba function a sweep job
    calls, with the argument types a job passes (`simulate` converts every input)."""
    road = RoadProfile("flat", 0.05, np.zeros(601))
    simulate(get_preset("thesis-truck"), road, speed_kmh=36.0, duration_s=0.5, run_in_s=0.1,
             taper_m=1.0, me_r_kgm=0.1).measures()


def warm_kernel(notify: Callable[[str], None], *, after_s: float = NOTICE_AFTER_S,
                work: Callable[[], None] = tiny_run, notice: str = COMPILE_NOTICE) -> bool:
    """Run `work` (compiling or loading the kernel) and call ``notify(notice)`` once if it has
    not finished after `after_s` seconds.

    Timing the call itself, rather than looking for numba's cache files, needs no knowledge of
    where numba keeps its cache (beside the module, ``NUMBA_CACHE_DIR`` or a user folder) nor
    of when it considers an entry stale (source, numba version, CPU). Returns whether the
    notice was given. An exception of `work` is raised here.
    """
    failure: list[BaseException] = []

    def target() -> None:
        try:
            work()
        except BaseException as exc:  # noqa: BLE001 - re-raised in the caller's thread
            failure.append(exc)

    thread = threading.Thread(target=target, name="truckride-warmup", daemon=True)
    thread.start()
    thread.join(after_s)
    noticed = thread.is_alive()
    if noticed:
        notify(notice)
        thread.join()
    if failure:
        raise failure[0]
    return noticed


def specialised_notice(n: int) -> str:
    """The line shown while the kernels specialised to `n` vehicle structures compile."""
    return (f"compiling the kernel specialised to {n} vehicle structure(s) of this sweep, "
            "5-45 s each, once per machine; later sweeps load it at once")


def warm_specialised(cases, notify: Callable[[str], None], *,
                     after_s: float = NOTICE_AFTER_S) -> None:
    """Compile (or load) the specialised kernel of each case in this process, so that the
    workers load it from the disk cache instead of each compiling it, and record it as
    compiled (`specialise.mark_compiled`).

    `cases` are ``(structure, vehicle, road, kwargs)``: per vehicle structure, one job's
    vehicle, road and `simulate` keywords (its settings with a short window). The short run
    compiles the kernel; its numerical fate does not matter here (the job reports its own).
    """
    cases = list(cases)
    if not cases:
        return

    def work() -> None:
        for structure, vehicle, road, kwargs in cases:
            try:
                simulate(vehicle, road, record=False, kernel_variant="specialised", **kwargs)
            except SimulationError:
                pass
            mark_compiled(structure)

    warm_kernel(notify, after_s=after_s, work=work, notice=specialised_notice(len(cases)))
