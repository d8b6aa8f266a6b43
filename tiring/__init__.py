"""tiring: thousands of delayed-attraction ring swarms with collisions and collision avoidance.

Importing tiring never starts Taichi; the first simulation does (``tiring.runtime.ensure``).
"""
from .errors import ConfigError, SimulationError
from .params import Params, cbc_safety_bound
from .result import Result
from .store import open_results

__version__ = "0.1.0"

__all__ = ["Params", "ConfigError", "SimulationError", "Result", "simulate", "control",
           "open_results", "cbc_safety_bound", "run_batch", "tune", "__version__"]


def simulate(*args, **kwargs):
    from .engine import simulate as _simulate

    return _simulate(*args, **kwargs)


simulate.__doc__ = """Run one parameter set over seeds; see ``tiring.engine.simulate``."""


def control(*args, **kwargs):
    from .engine import control as _control

    return _control(*args, **kwargs)


control.__doc__ = """One application of F and the clip; see ``tiring.engine.control``."""


def run_batch(*args, **kwargs):
    from .engine import run_batch as _run_batch

    return _run_batch(*args, **kwargs)


def tune(*args, **kwargs):
    """Best cautiousness per grid cell with a fraction of the simulations; see
    ``tiring.tuning.driver.tune``."""
    from .tuning import tune as _tune

    return _tune(*args, **kwargs)
