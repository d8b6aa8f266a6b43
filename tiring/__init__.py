"""tiring: thousands of delayed-attraction ring swarms with collisions and collision avoidance.

Importing tiring never starts Taichi; the first simulation does (``tiring.runtime.ensure``).
``Result`` and ``open_results`` (numpy, zarr) are imported when first used, so a command-line
run that stops at a bad option does not pay for them.
"""
from .errors import ConfigError, SimulationError
from .params import Params, cbc_safety_bound
from .registry import Method, Rule, Scratch, Counter, WindowMetric

__version__ = "0.1.0"

__all__ = ["Params", "ConfigError", "SimulationError", "Result", "simulate", "control",
           "open_results", "cbc_safety_bound", "run_batch", "tune", "__version__", "Method",
           "Rule", "Scratch", "Counter", "WindowMetric", "register_method", "register_rule",
           "load_plugin"]


_LAZY = {"Result": ("result", "Result"), "open_results": ("store", "open_results")}


def __getattr__(name):
    if name in _LAZY:
        import importlib

        module, attr = _LAZY[name]
        value = getattr(importlib.import_module(f".{module}", __name__), attr)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def register_method(method, *, replace: bool = False):
    """Register an avoidance method from Python (docs/METHODS.md); its origin is "python
    MODULE" (in-process runs only). See ``tiring.registry.register_method``."""
    import dataclasses

    from . import registry

    registry.check_method(method)
    return registry.register_method(
        dataclasses.replace(method, origin=f"python {_module_name(method.avoid)}"), replace=replace)


def register_rule(rule, *, replace: bool = False):
    """Register a swarming rule from Python (docs/METHODS.md); see ``register_method``."""
    import dataclasses

    from . import registry

    registry.check_rule(rule)
    return registry.register_rule(
        dataclasses.replace(rule, origin=f"python {_module_name(rule.desired)}"), replace=replace)


def _module_name(ref) -> str:
    if isinstance(ref, str):
        return ref.partition(":")[0]
    return getattr(ref, "__module__", None) or "unknown"


def load_plugin(path):
    """Register the ``PLUGINS`` of a plug-in file (docs/METHODS.md); returns them. See
    ``tiring.plugins.load_file``."""
    from .plugins import load_file

    return load_file(path)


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
