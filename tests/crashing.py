"""Test helper: a process that dies like ``kill -9`` at a chosen point of a sweep or a tune.

``install(spec)`` patches tiring in this process; ``spec`` is
  ``written:K``  die (SIGKILL) right after the sweep driver wrote its K-th task's results,
                 before marking them done;
  ``done:K``     die right after it marked the cells of its K-th task done;
  ``round:K``    die right after the tuner's K-th round of simulations was written.
Run as a script, ``python tests/crashing.py SPEC ARGS...`` installs SPEC and runs the command
line ``tiring ARGS...`` (``tiring.cli.main``).
"""
import os
import signal
import sys


def _die():
    os.kill(os.getpid(), signal.SIGKILL)


def install(spec: str) -> None:
    where, _, k = spec.partition(":")
    k = int(k or 1)
    if where in ("written", "done"):
        from tiring import store

        count = {"written": 0}
        write, mark = store.Store.write_results, store.Store.mark_done

        def write_results(self, *args, **kw):
            out = write(self, *args, **kw)
            count["written"] += 1
            if where == "written" and count["written"] >= k:
                _die()
            return out

        def mark_done(self, *args, **kw):
            out = mark(self, *args, **kw)
            if where == "done" and count["written"] >= k:
                _die()
            return out

        store.Store.write_results, store.Store.mark_done = write_results, mark_done
    elif where == "round":
        from tiring.tuning import driver

        rounds = {"n": 0}
        evaluate = driver._Run.evaluate

        def evaluate_then_die(self, *args, **kw):
            out = evaluate(self, *args, **kw)
            rounds["n"] += 1
            if rounds["n"] >= k:
                _die()
            return out

        driver._Run.evaluate = evaluate_then_die
    else:
        raise ValueError(f"spec: {spec!r} is not written:K, done:K or round:K")


if __name__ == "__main__":
    sys.path.insert(0, os.getcwd())  # as ``python -m tiring.cli`` would: the tiring of this folder
    install(sys.argv[1])
    from tiring.cli import main

    main(sys.argv[2:])
