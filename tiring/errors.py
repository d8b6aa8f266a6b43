"""Exceptions raised by tiring."""


class ConfigError(ValueError):
    """An invalid parameter or input. The message names the field, the value and what is allowed."""


class SimulationError(RuntimeError):
    """A failure while running (a non-finite state, a buffer that cannot grow, ...)."""


class DamagedStoreError(ConfigError):
    """A store whose chunks fail their checksum (or cannot be decoded). The message names the
    array and the cell; rerunning the sweep recomputes what was lost."""
