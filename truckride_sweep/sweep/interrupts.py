"""Stopping a run cleanly on SIGINT (Ctrl-C) or SIGTERM.

While a run is on, the main thread's handler raises `RunInterrupted` at once when it is only
waiting for workers, but inside `deferred` (a job running in the main thread, a batch being
committed) it only notes the signal, and the block raises when it ends: a signal never lands
inside a numba kernel (where it would come out as a `SystemError` and be taken for a failed job)
or halfway through a commit. A second signal raises at once. Worker processes ignore SIGINT
(the terminal sends it to the whole process group); the main process stops them.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading

#: Signals that stop a run.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class RunInterrupted(KeyboardInterrupt):
    """A run stopped by a signal; finished batches are kept and the same command resumes it.

    A KeyboardInterrupt, so that no ``except Exception`` (a job's error capture) swallows it.
    """

    def __init__(self, signum: int, message: str = ""):
        super().__init__(message or f"interrupted by {signal_name(signum)}")
        self.signum = signum


class BatchAbandoned(Exception):
    """Raised in a worker thread to abandon its batch after a stop signal (an Exception, not a
    KeyboardInterrupt, so that the thread pool delivers it to the main thread)."""


class _State:
    signum: int | None = None
    depth: int = 0


_STATE = _State()


def _on_main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


def _handler(signum, frame) -> None:
    again = _STATE.signum is not None
    if not again:
        _STATE.signum = signum
    if _STATE.depth == 0 or again:
        raise RunInterrupted(_STATE.signum)


@contextlib.contextmanager
def stop_on_signals():
    """Install the run's SIGINT and SIGTERM handlers (main thread only; elsewhere a no-op)."""
    if not _on_main_thread():
        yield
        return
    previous = {s: signal.signal(s, _handler) for s in STOP_SIGNALS}
    _STATE.signum = None
    _STATE.depth = 0
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
        _STATE.signum = None
        _STATE.depth = 0


@contextlib.contextmanager
def deferred():
    """Hold a signal arriving in the block until it ends (main thread; elsewhere a no-op)."""
    if not _on_main_thread():
        yield
        return
    _STATE.depth += 1
    try:
        yield
    finally:
        _STATE.depth -= 1
    if _STATE.depth == 0 and _STATE.signum is not None:
        raise RunInterrupted(_STATE.signum)


def stop_requested() -> bool:
    """Whether a stop signal arrived during the run (worker threads poll this between jobs)."""
    return _STATE.signum is not None


def current_signal() -> int:
    """The stop signal that arrived (SIGINT if none did)."""
    return _STATE.signum if _STATE.signum is not None else int(signal.SIGINT)


def signal_name(signum: int) -> str:
    """"SIGINT", "SIGTERM", ..."""
    return signal.Signals(signum).name


def check_stop() -> None:
    """After a stop signal, abandon the batch: `RunInterrupted` in the main thread,
    `BatchAbandoned` in a worker thread (between jobs of a batch)."""
    if _STATE.signum is not None:
        if _on_main_thread():
            raise RunInterrupted(_STATE.signum)
        raise BatchAbandoned(signal_name(_STATE.signum))


def ignore_sigint_in_worker(main_pid: int) -> None:
    """In a worker process's main thread, ignore SIGINT: the run's main process decides."""
    if os.getpid() != main_pid and _on_main_thread():
        with contextlib.suppress(ValueError, OSError):
            if signal.getsignal(signal.SIGINT) is not signal.SIG_IGN:
                signal.signal(signal.SIGINT, signal.SIG_IGN)
