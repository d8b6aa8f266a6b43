"""The environment variables tiring reads: one table, each checked like an option.

``VARIABLES`` is the table (the README's "Environment variables" table shows the same rows).
``value(name)`` is the one way the rest of tiring reads a variable: the parsed value, or the
default when the variable is unset or empty; a value it cannot accept raises ``ConfigError``
naming the variable, the value and what is allowed. ``check_all()`` reads every one: the command
line calls it before any command runs, and sweeps and tunes before anything is created, so a bad
value is exit code 2 and one line, never a traceback and never a half-made store.

Nothing here imports Taichi.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Callable

from .errors import ConfigError


def _positive_int(text: str) -> int:
    n = int(text)  # ValueError for "abc", "1.5"
    if n < 1:
        raise ValueError
    return n


def _positive_float(text: str) -> float:
    x = float(text)
    if not (math.isfinite(x) and x > 0):
        raise ValueError
    return x


def _choice(*choices: str) -> Callable[[str], str]:
    def parse(text: str) -> str:
        value = text.strip().lower()
        if value not in choices:
            raise ValueError
        return value
    return parse


@dataclass(frozen=True)
class Variable:
    """One environment variable: its parser (text -> value, ValueError when it cannot accept
    the text), the value when unset, what the parser accepts and what it does."""

    name: str
    parse: Callable[[str], object]
    default: object
    accepts: str
    meaning: str


VARIABLES = {v.name: v for v in (
    Variable("TIRING_CPU_THREADS", _positive_int, None, "an integer >= 1",
             "Taichi CPU threads (default: every core); --workers sets it per worker"),
    Variable("TIRING_SPLIT_STEP", _choice("auto", "on", "off"), "auto", "auto, on or off",
             "one swarm's step over every thread (auto: for fewer swarms than threads, "
             "large N; on: wherever the method allows; off: never)"),
    Variable("TIRING_MAX_MEMORY_MB", _positive_float, None, "a number > 0 (MiB)",
             "memory a batch may take (default: this machine's memory)"),
    Variable("TIRING_MAX_NEIGHBOUR_MB", _positive_float, 4096.0, "a number > 0 (MiB)",
             "cap on a batch's neighbour lists when they grow"),
    Variable("TIRING_PROGRESS_SECONDS", _positive_float, 15.0, "a number > 0 (seconds)",
             "seconds between plain progress lines when stderr is not a terminal"),
    Variable("TIRING_CLAIM_TTL", _positive_float, 600.0, "a number > 0 (seconds)",
             "age after which another writer's task claim counts as abandoned"),
)}


def value(name: str):
    """The value of environment variable ``name`` (a key of ``VARIABLES``): parsed, or its
    default when unset or empty. ConfigError when the text is not acceptable."""
    var = VARIABLES[name]
    text = os.environ.get(name, "")
    if not text.strip():
        return var.default
    try:
        return var.parse(text.strip())
    except (ValueError, OverflowError):
        raise ConfigError(f"{name}: expected {var.accepts}, got {text!r}") from None


def check_all() -> None:
    """Read every variable of the table: ConfigError for the first unacceptable one."""
    for name in VARIABLES:
        value(name)


def markdown_table() -> str:
    """The table as Markdown rows (the README's "Environment variables" table)."""
    rows = ["| variable | accepts | default | what it does |", "|---|---|---|---|"]
    for v in VARIABLES.values():
        default = "unset" if v.default is None else f"`{v.default:g}`" if isinstance(v.default, float) \
            else f"`{v.default}`"
        rows.append(f"| `{v.name}` | {v.accepts} | {default} | {v.meaning} |")
    return "\n".join(rows)
