"""Exception types shared by every layer.

`InputError` is raised for anything the user can fix (a wrong spec key, a negative speed, a road
file with NaNs): the command line prints its message as one sentence and exits with code 2.
`SimulationError` is raised when a run fails numerically; a sweep records it as a failed job.
`interruption` tells a Ctrl-C that numba's dispatcher wrapped from an error of the run.
"""


class TruckrideError(Exception):
    """Base class of every error raised on purpose by truckride_sweep."""


class InputError(TruckrideError, ValueError):
    """Invalid user input; the message names the problem and the fix."""


class SimulationError(TruckrideError, RuntimeError):
    """A simulation that started but failed numerically (non-finite state)."""


def interruption(exc: BaseException) -> BaseException | None:
    """The interrupt behind `exc`, or None: a KeyboardInterrupt itself, or the `SystemError`
    numba's dispatcher raises when a KeyboardInterrupt is raised during a compiled call
    ("... returned a result with an exception set", the KeyboardInterrupt as its cause)."""
    seen = 0
    while exc is not None and seen < 8:
        if isinstance(exc, KeyboardInterrupt):
            return exc
        if not isinstance(exc, SystemError):
            return None
        exc = exc.__cause__ or exc.__context__
        seen += 1
    return None
