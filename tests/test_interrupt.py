"""Ctrl-C and SIGTERM: real signals sent to real `tiring` processes (a sweep, a tune, a single
run, a plot) while they work. SIGINT exits 130 with "tiring: interrupted", SIGTERM 143 with
"tiring: terminated (SIGTERM)", and a sweep's session record says it was interrupted.

Each process is signalled once it is inside its command (its store or session exists, its first
progress line is out, or matplotlib is loaded), a few seconds per case.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time

import pytest

HERE = os.path.dirname(__file__)
ROOT = os.path.dirname(HERE)
QUICK = os.path.join(ROOT, "results", "quick.zarr")
ENV = {**os.environ, "ENABLE_TAICHI_HEADER_PRINT": "0", "TIRING_PROGRESS_SECONDS": "0.2",
       "PYTHONPATH": ROOT + os.pathsep + os.environ.get("PYTHONPATH", "")}
# a sweep and a tune long enough to be caught working: 4 cells of potential at t_end = 30000 s (minutes)
SLOW_GRID = """name = "slow"
algorithms = ["potential"]
n_agents = [5]
radius = [0.0, 0.05]
sensing = [0.5, 1.0]
seeds = {range = [0, 2]}
task_swarms = 4
[cautiousness]
count = 2
[params]
t_end = 30000
window = 10
"""
EXPECTED = {signal.SIGINT: (130, "tiring: interrupted"),
            signal.SIGTERM: (143, "tiring: terminated (SIGTERM)")}


def _sessions(store):
    try:
        with open(os.path.join(store, "zarr.json"), encoding="utf-8") as f:
            return json.load(f)["attributes"].get("sessions", [])
    except (OSError, ValueError, KeyError):
        return []


def _has_mapped(pid: int, word: str) -> bool:
    try:
        with open(f"/proc/{pid}/maps", encoding="utf-8", errors="replace") as f:
            return word in f.read()
    except OSError:
        return False


class _Lines:
    """stderr lines of a process, collected by a thread."""

    def __init__(self, stream):
        self.lines: list[str] = []
        self._t = threading.Thread(target=self._read, args=(stream,), daemon=True)
        self._t.start()

    def _read(self, stream):
        for line in stream:
            self.lines.append(line.rstrip("\n"))

    def join(self):
        self._t.join(timeout=30)


def _signal_when(args, ready, sig, timeout=180):
    """Start `python -m tiring.cli ARGS`, send ``sig`` once ``ready(proc, stderr_lines)`` holds;
    returns (exit code, stderr lines)."""
    proc = subprocess.Popen([sys.executable, "-m", "tiring.cli", *args], env=ENV, cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    err = _Lines(proc.stderr)
    try:
        t0 = time.time()
        while not ready(proc, err.lines):
            assert proc.poll() is None, f"{args} ended before it was signalled: {err.lines[-5:]}"
            assert time.time() - t0 < timeout, f"{args} never became ready"
            time.sleep(0.05)
        waited = time.time() - t0
        proc.send_signal(sig)
        code = proc.wait(timeout=120)
        timing = f"(signalled after {waited:.1f} s, ended after {time.time() - t0:.1f} s)"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    err.join()
    return code, err.lines + ([timing] if code not in (130, 143) else [])


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_sweep_interrupted(tmp_path, sig):
    grid = tmp_path / "slow.toml"
    grid.write_text(SLOW_GRID)
    out = str(tmp_path / "s.zarr")
    code, lines = _signal_when(["run", "--grid", str(grid), "--out", out],
                               lambda p, e: bool(_sessions(out)), sig)
    want_code, want_line = EXPECTED[sig]
    assert code == want_code, lines[-5:]
    assert lines[-1] == want_line
    assert not any("Traceback" in line for line in lines)
    (session,) = _sessions(out)
    assert session["interrupted"] == sig.name and "finished" in session
    assert session["tasks_run"] < session["tasks"]  # it really stopped part way


def test_tune_interrupted(tmp_path):
    grid = tmp_path / "slow.toml"
    grid.write_text(SLOW_GRID)
    out = str(tmp_path / "t.zarr")
    code, lines = _signal_when(["tune", "--grid", str(grid), "--out", out],
                               lambda p, e: os.path.isfile(os.path.join(out, "zarr.json")),
                               signal.SIGINT)
    assert (code, lines[-1]) == EXPECTED[signal.SIGINT], lines[-5:]


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_single_run_interrupted(sig):
    # the first progress line comes when the run starts, before its first launch imports and builds
    # its kernels (a signal there met Taichi's catch-all: signals.check)
    code, lines = _signal_when(["run", "--algorithm", "none", "--n-agents", "5", "--t-end", "100000",
                                "--window", "10", "--seeds", "0:2"],
                               lambda p, e: any(line.startswith("tiring: none") for line in e), sig)
    assert (code, lines[-1]) == EXPECTED[sig], lines[-5:]


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_plot_interrupted(tmp_path, sig):
    # drawing every figure of the quick store takes tens of seconds; matplotlib is loaded
    # inside the command
    code, lines = _signal_when(["plot", QUICK, "--figure", "all", "--out", str(tmp_path / "figs")],
                               lambda p, e: _has_mapped(p.pid, "matplotlib"), sig)
    assert (code, lines[-1]) == EXPECTED[sig], lines[-5:]
    assert not any("Traceback" in line for line in lines)


def test_env_table_in_readme_matches_the_module():
    from tiring import env

    text = open(os.path.join(ROOT, "README.md"), encoding="utf-8").read()
    assert env.markdown_table() in text


def test_a_signal_whose_exception_a_library_swallowed_is_raised_again():
    """Taichi's decorators catch everything (a bare except) while a kernel module is imported: a
    signal raised there is raised again at the next progress update and when the command returns
    (a run interrupted during its first launch used to finish and exit 0)."""
    from tiring import progress, signals
    from tiring.errors import Interrupted

    with signals.raising():
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(1)  # the handler raises in here
        except BaseException:  # noqa: BLE001 - what the library does
            pass
        with pytest.raises(Interrupted) as caught:
            progress.Progress("x", 10, enabled=False).update(1)
        assert caught.value.exit_code == 143
    signals.check()  # outside the command line nothing is raised
