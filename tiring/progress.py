"""Progress of a long job on stderr: the one component behind ``tiring run``, sweeps and tuning.

On a terminal it draws a rich bar: label, bar, done/total, rate and ETA. When stderr is not a
terminal (a log file, SLURM, nohup) it writes plain lines instead, one every ``interval`` seconds
(``TIRING_PROGRESS_SECONDS``, default 15) and one at each ``mark`` (the end of a task), e.g.::

    tiring: demo: potential N=20: 120/360 sims (33.3%), 4.1 sims/s, ETA 0:00:58

The rate of a plain line is the average since this job started (so a resumed sweep's rate counts
only what it computed itself); the ETA is the remaining amount at that rate.
"""
from __future__ import annotations

import math
import sys
import threading
import time

DEFAULT_INTERVAL = 15.0  # seconds between plain lines


def hms(seconds) -> str:
    """'H:MM:SS', or 'unknown' for None or a non-finite value."""
    if seconds is None or not math.isfinite(seconds):
        return "unknown"
    s = int(round(seconds))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"


def _interval() -> float:
    from . import env

    return env.value("TIRING_PROGRESS_SECONDS")


class Progress:
    """Progress of ``total`` units (simulations, simulated seconds, ...) of which ``done`` were
    finished before this job started. Use as a context manager; ``update`` sets the amount done,
    ``mark`` also writes a plain line at once (call it when a task ends). ``enabled=False`` makes
    every method a no-op."""

    def __init__(self, label: str, total: float, *, done: float = 0.0, unit: str = "sims",
                 enabled: bool = True, stream=None, interval: float | None = None,
                 plain: bool | None = None):
        self.label, self.unit, self.enabled = label, unit, enabled
        self.total = float(total)
        self.start_done = self.completed = float(done)
        self.description = label
        self.stream = stream if stream is not None else sys.stderr
        self.interval = float(interval) if interval is not None else _interval()
        if plain is None:
            isatty = getattr(self.stream, "isatty", None)
            plain = not (callable(isatty) and isatty())
        self.plain = plain
        self._lock = threading.Lock()
        self._t0 = time.monotonic()
        self._last_line = self._t0
        self._printed = None  # the amount shown by the last plain line
        self._stop = threading.Event()
        self._ticker = None
        self._bar = None

    # ---- lifecycle
    def __enter__(self):
        if not self.enabled:
            return self
        if self.plain:
            self._ticker = threading.Thread(target=self._tick, name="tiring-progress", daemon=True)
            self._ticker.start()
        else:
            self._bar, self._task = self._rich()
            self._bar.start()
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self) -> None:
        if not self.enabled:
            return
        self._stop.set()
        if self._ticker is not None:
            self._ticker.join(timeout=5)
            self._ticker = None
            if self._printed != self.completed:
                self._line()
        if self._bar is not None:
            self._bar.stop()
            self._bar = None
        self.enabled = False

    # ---- updates
    def update(self, completed: float, description: str | None = None) -> None:
        """Set the amount done so far (clipped to the total) and, optionally, the label. A signal
        whose exception a library swallowed is raised again here (``signals.check``)."""
        from . import signals

        signals.check()
        if not self.enabled:
            return
        with self._lock:
            self.completed = min(float(completed), self.total)
            if description:
                self.description = description
        if self._bar is not None:
            kw = {"description": description} if description else {}
            self._bar.update(self._task, completed=self.completed, **kw)

    def mark(self, completed: float | None = None, description: str | None = None) -> None:
        """A task ended: update, and in plain mode write a line now."""
        if completed is not None or description:
            self.update(self.completed if completed is None else completed, description)
        if self.enabled and self.plain:
            self._line()

    # ---- what is shown
    def rate(self) -> float | None:
        """Units per second since this job started (None before anything was done)."""
        elapsed = time.monotonic() - self._t0
        gained = self.completed - self.start_done
        return gained / elapsed if elapsed > 0 and gained > 0 else None

    def eta(self) -> float | None:
        r = self.rate()
        left = self.total - self.completed
        return 0.0 if left <= 0 else (left / r if r else None)

    def text(self) -> str:
        """The plain line, without the trailing newline."""
        with self._lock:
            done, desc = self.completed, self.description
        pct = 100.0 * done / self.total if self.total > 0 else 100.0
        r = self.rate()
        rate = "-- " if r is None else f"{r:,.1f} "
        return (f"tiring: {desc}: {done:,.0f}/{self.total:,.0f} {self.unit} ({pct:.1f}%), "
                f"{rate}{self.unit}/s, ETA {hms(self.eta())}")

    def _line(self) -> None:
        line = self.text()
        with self._lock:
            self._printed = self.completed
            self._last_line = time.monotonic()
        try:
            print(line, file=self.stream, flush=True)
        except (OSError, ValueError):  # a closed or broken log must not stop the job
            pass

    def _tick(self) -> None:
        while not self._stop.wait(min(1.0, self.interval)):
            if time.monotonic() - self._last_line >= self.interval:
                self._line()

    def _rich(self):
        from rich.console import Console
        from rich.progress import BarColumn, Progress as RichProgress, ProgressColumn, TextColumn
        from rich.text import Text

        unit = self.unit
        outer = self

        class Rate(ProgressColumn):
            def render(self, task):
                s = task.speed
                return Text(f"-- {unit}/s" if s is None else f"{s:,.1f} {unit}/s")

        class Eta(ProgressColumn):
            def render(self, task):
                s = task.speed
                left = task.total - task.completed
                return Text("ETA " + hms(0.0 if left <= 0 else (left / s if s else outer.eta())))

        bar = RichProgress(
            TextColumn("[bold]{task.description}"), BarColumn(),
            TextColumn("{task.completed:,.0f}/{task.total:,.0f} " + unit), Rate(), Eta(),
            console=Console(file=self.stream), speed_estimate_period=120.0, transient=False)
        task = bar.add_task(self.description, total=self.total, completed=self.completed)
        return bar, task
