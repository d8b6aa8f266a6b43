"""Checks of command-line inputs that are not ``Params`` fields: a Dask scheduler address, plot and
animation options, output paths. Each raises ``ConfigError`` (exit code 2, one line naming the
option, the value and what is allowed) before anything is created or started.

Nothing here imports Taichi (matplotlib only to list the figure formats it can write).
"""
from __future__ import annotations

import math
import os
from urllib.parse import urlsplit

from .errors import ConfigError

SCHEDULER_SCHEMES = ("tcp", "tls", "ucx", "inproc", "ws", "wss")
MAX_FRAMES = 100_000  # an animation's frames (each is drawn and kept until the file is written)
MAX_FPS = 1000


def scheduler_address(address) -> str:
    """``tcp://host:port`` (or another Dask scheme) or ``host:port``; ConfigError otherwise."""
    bad = ConfigError(f"scheduler: expected an address like tcp://host:8786 or host:8786, got "
                      f"{address!r}")
    if not isinstance(address, str) or not address.strip() or any(c.isspace() for c in address):
        raise bad
    text = address if "://" in address else f"tcp://{address}"
    try:
        parts = urlsplit(text)
        port = parts.port  # ValueError for a port that is not a number in 0..65535
    except ValueError:
        raise bad from None
    if parts.scheme not in SCHEDULER_SCHEMES:
        raise ConfigError(f"scheduler: scheme {parts.scheme!r} of {address!r} is not one of "
                          f"{', '.join(SCHEDULER_SCHEMES)}")
    if parts.scheme != "inproc" and (not parts.hostname or parts.path not in ("", "/")
                                     or parts.query or parts.fragment):
        raise bad
    if port is None and "://" not in address:
        raise bad  # host:port without a port
    return address


def _finite(name: str, value, minimum=None, maximum=None):
    if value is None:
        return
    if not math.isfinite(value):
        raise ConfigError(f"{name}: must be finite, got {value!r}")
    if minimum is not None and value < minimum:
        raise ConfigError(f"{name}: must be >= {minimum}, got {value!r}")
    if maximum is not None and value > maximum:
        raise ConfigError(f"{name}: must be <= {maximum}, got {value!r}")


def figure_formats() -> list[str]:
    """File suffixes (without the dot) matplotlib can write: png, pdf, svg, ..."""
    from matplotlib.figure import Figure

    return sorted(Figure().canvas.get_supported_filetypes())


def out_folder(out: str, option: str = "out") -> None:
    """An output folder: an existing file there is refused; it must be creatable."""
    from .store import check_creatable

    if os.path.lexists(out) and not os.path.isdir(out):
        raise ConfigError(f"{option}: {out!r} is a file, not a folder")
    check_creatable(out)


def plot_options(figure: str, out: str, figures, *, radius=None, sensing=None, n_agents=None) -> None:
    """``tiring plot``'s options: a known figure, an output of a format matplotlib writes (a
    folder for 'all' or a path without a suffix), finite radius and sensing, N >= 2."""
    if figure != "all" and figure not in figures:
        raise ConfigError(f"figure: unknown value {figure!r}; allowed: {', '.join(figures)}, all")
    _finite("radius", radius, minimum=0.0)
    _finite("sensing", sensing, minimum=0.0)
    if n_agents is not None and n_agents < 2:
        raise ConfigError(f"n_agents: must be >= 2, got {n_agents}")
    suffix = os.path.splitext(out)[1].lstrip(".").lower()
    if figure == "all" or not suffix or os.path.isdir(out):
        out_folder(out)
        return
    formats = figure_formats()
    if suffix not in formats:
        raise ConfigError(f"out: {out!r}: matplotlib cannot write .{suffix} files "
                          f"(formats: {', '.join(formats)})")
    if os.path.lexists(out) and not os.path.isfile(out):
        raise ConfigError(f"out: {out!r} exists and is not a file")
    from .store import check_creatable

    check_creatable(out)


def animate_options(frames: int, fps: int, every, trail: float, out: str) -> None:
    """``tiring animate``'s options: 1..MAX_FRAMES frames, 1..MAX_FPS fps, every >= 1, a finite
    trail >= 0, an output .gif or .mp4 that is not a folder."""
    if not 1 <= frames <= MAX_FRAMES:
        raise ConfigError(f"frames: must be in [1, {MAX_FRAMES}], got {frames}")
    if not 1 <= fps <= MAX_FPS:
        raise ConfigError(f"fps: must be in [1, {MAX_FPS}], got {fps}")
    if every is not None and every < 1:
        raise ConfigError(f"every: must be >= 1, got {every}")
    _finite("trail", trail, minimum=0.0)
    suffix = os.path.splitext(out)[1].lower()
    if suffix not in ("", ".gif", ".mp4"):  # no suffix: .gif
        raise ConfigError(f"out: {out!r}: expected a .gif or .mp4 file")
    if os.path.isdir(out):
        raise ConfigError(f"out: {out!r} is a folder, not a file")
    from .store import check_creatable

    check_creatable(out)
