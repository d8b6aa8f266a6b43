"""Run a benchmark's worker source in a fresh process with another checkout's tiring: the shared
part of crossover_methods.py, sweep_cell.py and few_big_swarms.py.

``run(checkout, worker, *args)`` runs ``python -P -c PRELUDE + worker args`` with PYTHONPATH =
``checkout`` (``-P``: ``python -c`` would otherwise put the working directory first on sys.path,
as in ``tiring.bench.run_worker``) and returns its last stdout line. PRELUDE defines
``timed_batch(params, seeds, **kw)``: a 2-step warm-up of the same batch (the compile stays out),
then ``tiring.run_batch`` timed: (results, wall seconds, CPU seconds of the process).
"""
import os
import subprocess
import sys

PRELUDE = r'''
import resource, time
import tiring


def timed_batch(params, seeds, **kw):
    tiring.run_batch([p.replace(t_end=2 * p.time_step, window=p.time_step) for p in params], seeds, **kw)
    r0 = resource.getrusage(resource.RUSAGE_SELF)
    t0 = time.perf_counter()
    out = tiring.run_batch(params, seeds, **kw)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_SELF)
    return out, wall, r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime
'''


def run(checkout: str, worker: str, *args) -> str:
    env = dict(os.environ, PYTHONPATH=os.path.abspath(checkout))
    out = subprocess.run([sys.executable, "-P", "-c", PRELUDE + worker, *map(str, args)], env=env,
                         capture_output=True, text=True, check=True)
    return out.stdout.strip().splitlines()[-1]
