"""truckride-sweep: batch parametric ride and road-damage sweeps of a two-axle truck.

The physical model is specified in MODEL.md (drawn from the thesis "Ride dynamic response of
commercial vehicles subjected to wheel unbalance and non-uniformity effects").
"""

__version__ = "0.1.0"
#: Version of the physical model and measures. Bump it whenever a change alters any number a
#: simulation or a measure produces, so that results tables say which model made them.
MODEL_VERSION = "1.0"

from truckride_sweep.errors import InputError, SimulationError, TruckrideError  # noqa: E402

__all__ = ["__version__", "MODEL_VERSION", "InputError", "SimulationError", "TruckrideError"]
