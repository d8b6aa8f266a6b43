"""The ``tiring`` command line: options become ``Params``, then the library does the work.

Exit codes: 0 success; 2 bad input (one line on stderr); 1 failure while running; 130 interrupted.
Progress goes to stderr, data to stdout or files.
"""
from __future__ import annotations

import functools
import inspect
import json
import sys
from dataclasses import fields
from typing import Annotated, Optional

import typer

from . import checks, env, signals
from .errors import ConfigError, Interrupted, SimulationError
from .progress import Progress

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="Simulate thousands of ring swarms with collisions and collision avoidance.")

Arch = Annotated[Optional[str], typer.Option(help="cpu, gpu or auto (default cpu)")]
Precision = Annotated[Optional[str], typer.Option(help="f32 or f64 (default f64)")]
Methods = Annotated[Optional[list[str]], typer.Option(
    "--methods", help="a plug-in file (Python defining PLUGINS, docs/METHODS.md) to load first; repeatable")]
DEFAULT_SEEDS = "0:8"  # the seeds of `tiring run` without --seeds
_TYPES = {"str": str, "int": int, "float": float, "float | None": float, "bool": bool}


def params_options() -> list[inspect.Parameter]:
    """One command-line option per ``Params`` field (SPEC section 1 names, with dashes), its help
    the field's doc and its default; every option's value is None when not given, so ``Params``
    fills in its own defaults (the one source of them)."""
    from .params import Params

    out = []
    for f in fields(Params):
        kind = _TYPES[f.type] if isinstance(f.type, str) else f.type
        dashed = f.name.replace("_", "-")
        names = [f"--{dashed}/--no-{dashed}"] if kind is bool else [f"--{dashed}"]
        doc = f.metadata.get("doc", f.name)
        default = "" if f.default is None else f" (default {f.default})"
        option = typer.Option(*names, help=doc + default, show_default=False)
        out.append(inspect.Parameter(f.name, inspect.Parameter.KEYWORD_ONLY, default=None,
                                     annotation=Annotated[Optional[kind], option]))
    return out


def with_params_options(command):
    """``command(given, **own)`` as a typer command that also takes every ``Params`` option:
    ``given`` is the dict of the Params fields given on the command line (None left out)."""
    own = list(inspect.signature(command, eval_str=True).parameters.values())[1:]
    extra = params_options()
    names = [p.name for p in extra]

    @functools.wraps(command)
    def wrapper(**kw):
        given = {name: kw.pop(name) for name in names}
        return command({k: v for k, v in given.items() if v is not None}, **kw)

    parameters = extra + own
    wrapper.__signature__ = inspect.Signature([p.replace(kind=inspect.Parameter.KEYWORD_ONLY) for p in parameters])
    wrapper.__annotations__ = {p.name: p.annotation for p in parameters}
    del wrapper.__wrapped__  # typer reads the signature above, not the command's own
    return wrapper


def load_methods(paths) -> None:
    """Register the plug-ins of the ``--methods`` files (before any option names them)."""
    if paths:
        from .plugins import load_files

        load_files(paths)


def _params(given: dict):
    from .params import Params

    return Params(**given)


def seeds_from_text(text: str):
    """'0:8' (half-open range, returned as a ``range``) or '0,3,5' (a list)."""
    text = text.strip()
    try:
        if ":" in text:
            a, b = text.split(":")
            lo, hi = int(a), int(b)
            if lo < 0 or hi <= lo:
                raise ValueError
            return range(lo, hi)
        seeds = [int(x) for x in text.split(",")]
        if any(s < 0 for s in seeds):
            raise ValueError
        return seeds
    except ValueError:
        raise ConfigError(f"seeds: {text!r} is not a range like 0:8 or a list like 0,3,5 of seeds >= 0") from None


def _table(res) -> str:
    from .result import METRICS

    cols = ["seed", "lam", "fatness", "tangentness", "collisions", "coll_window", "brakes", "lp3",
            "fallbacks", "min_dist", "radius", "speed"]
    keys = ["seeds", "lam", "fatness", "tangentness", "collisions", "collisions_window", "brakes",
            "lp3", "fallbacks", "min_distance", "ring_radius", "speed"]
    more = list(getattr(res, "more", None) or {})  # a plug-in's counters and window metrics
    cols += [m[:11] for m in more]
    keys += more
    lines = ["  ".join(f"{c:>11}" for c in cols)]

    def fmt(v):
        if isinstance(v, (int,)) or (hasattr(v, "dtype") and v.dtype.kind in "iu"):
            return f"{int(v):>11d}"
        return f"{float(v):>11.4f}"

    for s in range(len(res)):
        lines.append("  ".join(fmt(getattr(res, k)[s]) for k in keys))
    means = res.means()
    lines.append("  ".join([f"{'mean':>11}"] + [f"{means[k]:>11.4f}" for k in keys[1:]]))
    assert set(keys[1:]) <= set(METRICS) | set(more)
    return "\n".join(lines)


GRID_ONLY = ("out", "workers", "scheduler", "overwrite")  # `tiring run` options for --grid alone


def _flag(name: str, value) -> str:
    """The command-line spelling of option ``name`` (a flag shows both of its forms)."""
    if name == "as_json":
        return "--json"
    flag = "--" + name.replace("_", "-")
    return f"{flag}/--no-{flag[2:]}" if isinstance(value, bool) else flag


def _first_given(options: dict):
    """The first name in ``options`` (name -> value) that was given: not None or False."""
    return next((k for k, v in options.items() if v not in (None, False)), None)


def _refuse_mixed(grid, given: dict, single: dict, sweep: dict) -> None:
    """ConfigError naming the first option that does not belong with (or without) --grid:
    ``given`` the Params options given, ``single`` and ``sweep`` the other options of each mode
    (name -> value, None or False when not given)."""
    if grid is not None:
        wrong = next(iter(given), None) or _first_given(single)
        if wrong:
            raise ConfigError(f"{wrong}: {_flag(wrong, given.get(wrong, single.get(wrong)))} is a "
                              f"single-run option: a sweep (--grid) takes its parameters and seeds "
                              f"from the grid")
    else:
        wrong = _first_given(sweep)
        if wrong:
            raise ConfigError(f"{wrong}: {_flag(wrong, sweep[wrong])} is for sweeps; it needs --grid")


@app.command()
@with_params_options
def run(
    given: dict, *,
    seeds: Annotated[Optional[str], typer.Option(help=f"seeds: 0:8 (half-open) or 0,3,5 (default {DEFAULT_SEEDS})")] = None,
    arch: Arch = None, precision: Precision = None,
    as_json: Annotated[bool, typer.Option("--json", help="print the Result summary as JSON")] = False,
    grid: Annotated[Optional[str], typer.Option(help="run a sweep: a preset name or a TOML file")] = None,
    out: Annotated[Optional[str], typer.Option(help="sweep store (zarr directory)")] = None,
    workers: Annotated[Optional[int], typer.Option(help="Dask LocalCluster process workers")] = None,
    scheduler: Annotated[Optional[str], typer.Option(help="address of a running Dask scheduler")] = None,
    overwrite: Annotated[bool, typer.Option(help="replace a store made from another grid")] = False,
    methods: Methods = None,
):
    """Run one parameter set over seeds, or with --grid a whole sweep into a zarr store."""
    load_methods(methods)
    _refuse_mixed(grid, given, {"seeds": seeds, "as_json": as_json},
                  {"out": out, "workers": workers, "scheduler": scheduler, "overwrite": overwrite})
    if grid is not None:
        if out is None:
            raise ConfigError("out: --grid needs --out STORE")
        from . import sweep

        sweep.run_grid(grid, out, workers=workers, scheduler=scheduler, overwrite=overwrite,
                       arch=arch, precision=precision, progress=True)
        return
    # the run's one validation pass, before the progress bar starts (what reaches the engine fits)
    params = _params(given)
    seed_list = seeds_from_text(DEFAULT_SEEDS if seeds is None else seeds)
    from . import runtime  # (numpy and the engine: only for a run that gets this far)
    from .engine import check_plugins, check_simulation, simulate_checked

    checked = check_simulation(params, seed_list, arch=arch, precision=precision)
    # a plug-in that does not compile or writes agent state: refused before the run's progress
    runtime.ensure(checked.arch, checked.precision)
    check_plugins([params.algorithm], [params.rule], arch=checked.arch, precision=checked.precision)

    label = f"{params.algorithm} N={params.n_agents} x{len(seed_list)} seeds"
    with Progress(label, params.t_end, unit="sim-s") as bar:
        res = simulate_checked(checked, progress=lambda done, total:
                               bar.update(params.t_end * done / max(total, 1)))
    if as_json:
        print(json.dumps(res.to_dict()))
    else:
        print(f"# {params.algorithm}: N={params.n_agents} r={params.radius:g} l_r={params.sensing:g} "
              f"c_r={params.cautiousness:g} t_end={params.t_end:g} s window={params.window:g} s "
              f"dt={res.dt:.6g} s delay={res.delay_steps} steps ({res.effective_delay:.6g} s) "
              f"{res.precision} {res.arch} {res.wall_seconds:.1f} s wall")
        print(_table(res))


@app.command()
def status(store: str,
           verify: Annotated[bool, typer.Option("--verify/--no-verify", help="read every chunk back and name the damaged cells (about 1 s per 4 000 chunks, 11 per cell)")] = True):
    """Completion per algorithm of a sweep store (its measured rate, any damaged cells) or of a tune store."""
    from .status import status_text

    print(status_text(store, verify=verify))


@app.command()
def plot(store: str,
         figure: Annotated[str, typer.Option(help="cloud, best, lines, tuning, curves, scaling or all")] = "all",
         out: Annotated[str, typer.Option(help="output file (a directory for 'all')")] = "results/figures",
         radius: Annotated[Optional[float], typer.Option(help="radius for the tuning and curves figures (default: grid value nearest 0.08) and the scaling figure (nearest 0.15)")] = None,
         sensing: Annotated[Optional[float], typer.Option(help="sensing radius for the scaling figure (default: nearest 1.0)")] = None,
         n_agents: Annotated[Optional[int], typer.Option("--n-agents", help="N for the cloud/best/lines/tuning figures (default 20)")] = None):
    """Draw the paper's figures from a sweep (or tune) store. Never starts Taichi."""
    from . import plots

    checks.plot_options(figure, out, plots.FIGURES, radius=radius, sensing=sensing, n_agents=n_agents)
    written = plots.plot(store, figure, out, radius=radius, sensing=sensing, n_agents=n_agents)
    for path in (written or []):
        print(path)


@app.command()
@with_params_options
def animate(
    given: dict, *,
    seed: Annotated[int, typer.Option(help="the seed to animate")] = 0,
    out: Annotated[str, typer.Option(help="output .gif (or .mp4 when ffmpeg is available)")] = "ring.gif",
    frames: Annotated[int, typer.Option(help="frames in the animation")] = 200,
    fps: Annotated[int, typer.Option(help="frames per second")] = 20,
    every: Annotated[Optional[int], typer.Option(help="simulation steps between frames (default: spread the frames over the whole run; otherwise only the steps shown are simulated)")] = None,
    trail: Annotated[float, typer.Option(help="trail length, simulated seconds")] = 10.0,
    arch: Arch = None,
    methods: Methods = None,
):
    """Animate one seed of one parameter set."""
    load_methods(methods)
    params = _params(given)
    if seed < 0:
        raise ConfigError(f"seed: must be >= 0, got {seed}")
    checks.animate_options(frames, fps, every, trail, out)
    from . import animate as anim  # (numpy: only for options that passed)

    for path in anim.animate(params, seed, out, frames=frames, fps=fps, every=every, trail=trail,
                             arch=arch):
        print(path)


@app.command()
def snapshots(out: Annotated[str, typer.Option(help="output directory")] = "results/snapshots",
              situations: Annotated[Optional[str], typer.Option(help="a TOML file of your own situations ([[situation]] key, caption, seed, [situation.params]) instead of the paper's")] = None,
              methods: Methods = None):
    """Render the six situations of the paper's Figure 1 and a strip of rings with their lambda."""
    from . import animate as anim

    load_methods(methods)
    own = anim.read_situations(situations) if situations is not None else None
    checks.out_folder(out)

    for path in anim.snapshots(out, situations=own) or []:
        print(path)


@app.command()
def tune(
    *,
    grid: Annotated[str, typer.Option(help="a preset name or a TOML grid file")],
    out: Annotated[Optional[str], typer.Option(help="tune store (zarr directory)")] = None,
    budget: Annotated[float, typer.Option(help="fraction of the exhaustive simulations")] = 0.1,
    overwrite: Annotated[bool, typer.Option(help="replace a store made from another grid")] = False,
    replay: Annotated[Optional[str], typer.Option(help="judge the tuner against this complete sweep store of the grid instead (lookups, no simulation)")] = None,
    tuning_seeds: Annotated[Optional[int], typer.Option("--tuning-seeds", help="the grid's first K seeds tune (default: all; with --replay: half), the rest are held out")] = None,
    splits: Annotated[Optional[int], typer.Option(help="with --replay: score over this many seed splits (default 16)")] = None,
    partial: Annotated[bool, typer.Option(help="with --replay: replay the store's finished cells only")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="with --replay: print the summary as one JSON line")] = False,
    workers: Annotated[Optional[int], typer.Option(help="processes, one algorithm each (default: one per core)")] = None,
    confirm: Annotated[bool, typer.Option(help="then run every answer on the tuning seeds it was not run on (beyond the budget; answers unchanged), so its lambda is measured")] = False,
    arch: Arch = None, precision: Precision = None,
    methods: Methods = None,
):
    """Find each cell's best cautiousness with a fraction of the simulations (resumable)."""
    from . import tuning as t

    load_methods(methods)
    replay_only = {"splits": splits, "partial": partial, "as_json": as_json}
    tune_only = {"out": out, "overwrite": overwrite, "workers": workers, "confirm": confirm,
                 "arch": arch, "precision": precision}
    given, why = ((tune_only, "runs or stores simulations; --replay only looks them up in a "
                              "complete sweep store") if replay is not None
                  else (replay_only, "needs --replay STORE"))
    wrong = _first_given(given)
    if wrong is not None:
        raise ConfigError(f"{wrong}: {_flag(wrong, given[wrong])} {why}")
    if replay is not None:
        summary = t.replay(grid, replay, budget=budget, tuning_seeds=tuning_seeds,
                           partial=partial, **({} if splits is None else {"splits": splits}))
        print(json.dumps(summary) if as_json else t.format_replay(summary))
        return
    summary = t.tune(grid, out, budget=budget, tuning_seeds=tuning_seeds, overwrite=overwrite,
                     arch=arch, precision=precision, progress=True, workers=workers, confirm=confirm)
    print(f"{summary['store']}: {summary['cells']} cells, {summary['simulations_run']} simulations run "
          f"this time (exhaustive: {summary['exhaustive_simulations']}), {summary['seconds']:.1f} s")


@app.command()
def bench(
    *, arch: Arch = None, precision: Annotated[str, typer.Option(help="f32 or f64")] = "f32",
    algorithm: Annotated[Optional[str], typer.Option(help="one method (default: all available)")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="print JSON")] = False,
    quick: Annotated[bool, typer.Option(help="shorter workloads (less stable figures)")] = False,
    workload: Annotated[str, typer.Option(help="'anchors' (beside numpy, RVO2, OSQP), 'paper' "
                                              "(the paper's workloads, f64, threads) or 'large' "
                                              "(one N = 10 000 swarm, every thread vs one)")] = "anchors",
    methods: Methods = None,
    worker: Annotated[Optional[str], typer.Option(hidden=True, help="run one workload (JSON) in this process and print its JSON report (the bench's own child processes)")] = None,
):
    """Agent-steps per second per method, beside anchors measured in the same run."""
    from . import bench as b

    load_methods(methods)

    if worker is not None:
        print(json.dumps(b.measure(json.loads(worker))))
        return
    report, text = b.run_workload(workload, arch=arch, precision=precision, algorithm=algorithm,
                                  quick=quick)
    print(json.dumps(report, indent=1) if as_json else text)


def _interruption_inside(error: BaseException):
    """(signal name, exit code) when ``error`` was raised while handling an interruption."""
    seen = set()
    while error is not None and id(error) not in seen:
        seen.add(id(error))
        if isinstance(error, Interrupted):
            return error.signal_name, error.exit_code
        if isinstance(error, KeyboardInterrupt):
            return "SIGINT", 130
        error = error.__cause__ or error.__context__
    return None


def _exit_interrupted(name: str, code: int):
    signals.settle()
    print("tiring: interrupted" if name == "SIGINT" else f"tiring: terminated ({name})",
          file=sys.stderr)
    sys.exit(code)


def main(argv=None):
    """Entry point: map errors to exit codes (2 bad input, 1 failure, 130 interrupted by SIGINT,
    143 terminated by SIGTERM). The environment variables are checked first, like options."""
    try:
        with signals.raising():
            env.check_all()
            code = app(args=argv, standalone_mode=False, prog_name="tiring")
            signals.check()  # a signal whose exception a library swallowed (signals.check)
    except ConfigError as e:
        print(f"tiring: error: {e}", file=sys.stderr)
        sys.exit(2)
    except Interrupted as e:
        _exit_interrupted(e.signal_name, e.exit_code)
    except KeyboardInterrupt:
        _exit_interrupted("SIGINT", 130)
    except (SimulationError, OSError) as e:  # OSError: a disk or file failure while running
        print(f"tiring: failed: {e}", file=sys.stderr)
        sys.exit(1)
    except Exception as e:  # typer vendors click: recognise its exceptions by class name
        stop = _interruption_inside(e)
        if stop is not None:  # a library turned the signal's exception into another one
            _exit_interrupted(*stop)
        names = {cls.__name__ for cls in type(e).__mro__}
        if "UsageError" in names:
            message = e.format_message().replace("\n", " ").strip()
            if message:  # (empty when no arguments were given and the help was shown)
                print(f"tiring: error: {message}", file=sys.stderr)
            sys.exit(2)
        if "Abort" in names:
            _exit_interrupted("SIGINT", 130)
        if "Exit" in names:
            sys.exit(getattr(e, "exit_code", 0))
        raise
    # without standalone mode typer returns what would have been the exit code (130 for a
    # KeyboardInterrupt it caught itself)
    if code == 130:
        _exit_interrupted("SIGINT", 130)
    if isinstance(code, int) and not isinstance(code, bool) and code:
        sys.exit(code)


if __name__ == "__main__":
    main()
