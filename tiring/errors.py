"""Exceptions raised by tiring."""


class ConfigError(ValueError):
    """An invalid parameter or input. The message names the field, the value and what is allowed."""


class SimulationError(RuntimeError):
    """A failure while running (a non-finite state, a buffer that cannot grow, ...)."""


class DamagedStoreError(ConfigError):
    """A store whose chunks fail their checksum (or cannot be decoded). The message names the
    array and the cell; rerunning the sweep recomputes what was lost."""


class Interrupted(BaseException):
    """SIGINT or SIGTERM arrived while the command line ran (raised by its signal handler, a
    ``BaseException`` like ``KeyboardInterrupt``, so ``finally`` blocks run and nothing catches it
    as an error). ``signal_name``: 'SIGINT' or 'SIGTERM'; ``exit_code``: 130 or 143."""

    def __init__(self, signum: int):
        import signal

        self.signal_name = signal.Signals(signum).name
        self.exit_code = 128 + int(signum)
        super().__init__(self.signal_name)


def interruption_name(error: BaseException) -> str | None:
    """'SIGINT' or 'SIGTERM' when ``error`` is an interruption (``Interrupted`` or a
    ``KeyboardInterrupt``), else None."""
    if isinstance(error, Interrupted):
        return error.signal_name
    if isinstance(error, KeyboardInterrupt):
        return "SIGINT"
    return None
