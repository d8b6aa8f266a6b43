"""The progress component: plain lines when stderr is not a terminal (logs, SLURM, nohup)."""
from __future__ import annotations

import io
import re
import time

from tiring.progress import Progress, hms

LINE = re.compile(r"^tiring: (.+): ([\d,]+)/([\d,]+) (\S+) \((\d+\.\d)%\), (--|[\d,.]+) \S+/s, ETA (\S+)$")


def test_plain_lines_at_interval_and_at_marks():
    out = io.StringIO()
    with Progress("job", 100, done=10, unit="sims", stream=out, interval=0.2) as bar:
        assert bar.plain  # a StringIO is not a terminal
        bar.update(20, "job: part 1")
        time.sleep(0.7)  # the ticker writes about 3 lines meanwhile
        n_ticks = len(out.getvalue().splitlines())
        bar.mark(60, "job: part 2")  # a task's end: a line at once
        assert out.getvalue().splitlines()[-1].startswith("tiring: job: part 2: 60/100 sims (60.0%)")
    lines = out.getvalue().splitlines()
    assert 2 <= n_ticks <= 5, lines
    for line in lines:
        m = LINE.match(line)
        assert m, line
    last = LINE.match(lines[-1])
    assert last.group(2) == "60" and last.group(3) == "100"
    assert last.group(6) != "--" and last.group(7) != "unknown"  # rate and ETA once work was done
    # the rate counts only this job's work (50 sims since the start at 10)
    assert bar.rate() is not None and bar.rate() < 50 / 0.7 * 1.01


def test_disabled_and_clipped():
    out = io.StringIO()
    with Progress("x", 10, stream=out, enabled=False) as bar:
        bar.update(5)
        bar.mark(10)
    assert out.getvalue() == ""
    with Progress("y", 10, stream=out, interval=60) as bar:
        bar.update(50)  # clipped to the total
    assert out.getvalue().splitlines() == ["tiring: y: 10/10 sims (100.0%), " + out.getvalue().split(", ")[1] + ", ETA 0:00:00"]


def test_hms():
    assert hms(3725.4) == "1:02:05" and hms(None) == "unknown" and hms(float("inf")) == "unknown"
