"""Exceptions raised by tiring."""


class ConfigError(ValueError):
    """An invalid parameter or input. The message names the field, the value and what is allowed."""


class SimulationError(RuntimeError):
    """A failure while running (a non-finite state, a buffer that cannot grow, ...)."""
