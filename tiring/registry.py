"""The one table of collision-avoidance methods.

Each entry names the Taichi module under ``tiring/kernels/avoid/`` that implements the method's
``avoid`` function, the range of its cautiousness parameter c_r (SPEC section 4), how sweeps space
c_r over that range, its default simulated time (SPEC section 1), its names in figures, and the
stage through which ``tiring.engine`` runs it (``tiring.stage``). Importing this module never
imports Taichi: kernel modules and stages are loaded only when a simulation starts.
"""
from __future__ import annotations

from dataclasses import dataclass
import importlib
import importlib.util


@dataclass(frozen=True)
class Method:
    name: str
    caut_min: float
    caut_max: float
    caut_scale: str  # "linear" or "log": how sweeps space c_r
    t_end: float  # default simulated seconds
    caut_meaning: str
    label: str = ""  # display name in figures and animations
    caut_short: str = ""  # c_r's meaning and unit, short enough for an axis label
    stage: str = "tiring.stage:KernelStage"  # module:class of the stage that runs the method

    def module(self):
        """The Taichi module that defines ``avoid(sw, s, i, u_star) -> vec2``."""
        return importlib.import_module(f"tiring.kernels.avoid.{self.name}")

    def stage_class(self):
        """The class named by ``stage`` (``tiring.stage`` says what a stage does)."""
        module, name = self.stage.split(":")
        return getattr(importlib.import_module(module), name)


METHODS: dict[str, Method] = {
    "none": Method("none", float("-inf"), float("inf"), "linear", 12000.0, "unused",
                   label="None", caut_short="unused"),
    "potential": Method("potential", 0.0, 1.0, "linear", 32000.0, "repulsive force multiplier",
                        label="Potential", caut_short="force multiplier"),
    "gyro": Method("gyro", 0.0, 1.0, "linear", 32000.0, "steering force multiplier",
                   label="Gyro", caut_short="force multiplier"),
    "cbc": Method("cbc", 1e-5, 1e5, "log", 12000.0, "factor slowing the approach to the barrier",
                  label="CBC", caut_short="barrier factor", stage="tiring.cbc_stage:CBCStage"),
    "orca": Method("orca", 0.1, 10.0, "log", 12000.0, "time horizon, seconds",
                   label="ORCA", caut_short="time horizon, s"),
}


def get(name: str) -> Method:
    from .errors import ConfigError

    if name not in METHODS:
        raise ConfigError(f"algorithm: unknown value {name!r}; allowed: {', '.join(METHODS)}")
    return METHODS[name]


def available() -> list[str]:
    """The registered methods whose kernel module is installed: every one in a complete install
    (tests/test_registry.py checks that each imports); a partial copy of the package may lack some."""
    return [name for name in METHODS
            if importlib.util.find_spec(f"tiring.kernels.avoid.{name}") is not None]
