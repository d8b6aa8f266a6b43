"""Numbers and tables of results/REPORT.md, from sweep stores (the analysis is tiring.analysis).

    python results/analyze.py numbers results/paper-lite.zarr results/paper-lite-numbers.json
    python results/analyze.py numbers results/quick.zarr results/quick-numbers.json
    python results/analyze.py numbers results/quick-paper.zarr results/quick-paper-numbers.json
    python results/analyze.py tune results/quick.zarr results/quick-tune.zarr results/quick-tune-numbers.json
    python results/analyze.py table NAME results/paper-lite-numbers.json [results/quick-numbers.json]
    python results/analyze.py table compare results/quick-paper-numbers.json results/paper-lite-numbers.json
    python results/analyze.py table replay results/tuner-ref-replay-5.json [OLD.json]
    python results/analyze.py tuned results/paper-tuned.zarr results/paper-tuned-numbers.json
    python results/analyze.py table tuned results/paper-tuned-numbers.json results/paper-lite-numbers.json
    python results/analyze.py table tuned_fig5 results/paper-tuned-numbers.json results/paper-lite-numbers.json
    python results/analyze.py table heldout results/paper-tuned-heldout.json results/paper-tuned-heldout-cells.json
    python results/analyze.py check results/REPORT.md
    python results/analyze.py fill results/REPORT.md

``numbers`` writes every number the report quotes as JSON beside the report; ``tune`` the numbers
of the tuner's section (a tune store made with ``--tuning-seeds K`` against the exhaustive sweep of
the same grid, both scored on the held-out seeds); ``tuned`` the numbers of a tune store read at
its tuned c_r (``tiring.analysis.analyse_tuned``). ``table`` prints one
of the report's markdown tables (TABLES) from such a JSON file; the tables that compare two stores
(``compare``, ``common``) take the other store's numbers as the second file (quick's, for two run
lengths; paper-lite's, for two resolutions at the same run lengths) and label its columns with its
grid's name. ``check`` verifies that every table in the
report that follows its ``table`` command is exactly what that command prints now; ``fill`` writes
those tables into the report. Intervals are 95% seed-bootstrap intervals (tiring/analysis.py).
"""
from __future__ import annotations

import json
from pathlib import Path
import sys

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tiring import analysis  # noqa: E402

ORDER = ("orca", "cbc", "potential", "gyro")


def iv(x, digits=2) -> str:
    """'0.50 [0.47, 0.53]' from an interval dict."""
    return f"{x['value']:.{digits}f} [{x['lo']:.{digits}f}, {x['hi']:.{digits}f}]"


def _algs(n):
    return [a for a in ORDER if a in n["labels"]]


def _r_head(n, first="method"):
    cols = [f"r = {r:g}" for r in n["radius"]]
    return f"| {first} | " + " | ".join(cols) + " |\n|---|" + "---|" * len(cols) + "\n"


def t_best(n, _=None) -> str:
    """Figure 5: best lambda over c_r averaged over l_r, per r; the cell average; the held-out value."""
    out = _r_head(n)[:-1].replace(" |\n|", " | all cells | held out, all cells |\n|", 1)
    out = out.rstrip("\n") + "---|---|\n"
    b = n["best_lambda"]
    for a in _algs(n):
        cells = " | ".join(iv(x) for x in b["vs_r"][a])
        out += f"| {n['labels'][a]} | {cells} | {iv(b['average'][a])} | {iv(b['held_out_average'][a])} |\n"
    return out


def t_beat(n, _=None) -> str:
    c = n["claims"]["beat"]
    out = ("| pair | difference, all cells | without r = 0 | held out, all cells | "
           + " | ".join(f"r = {r:g}" for r in n["radius"]) + " |\n|---|---|---|---|"
           + "---|" * len(n["radius"]) + "\n")
    for k, v in c["pairs"].items():
        g, w = k.split(">")
        per_r = " | ".join(iv(x) for x in c["per_r"][k])
        out += (f"| {n['labels'][g]} - {n['labels'][w]} | {iv(v)} | {iv(c['pairs_without_r0'][k])} | "
                f"{iv(c['pairs_held_out'][k])} | {per_r} |\n")
    return out


def _falls_computed(m) -> bool:
    """Whether a method's "lambda falls with r" entry has a value (NaN while no cell is)."""
    return m["end_to_end"]["lo"] == m["end_to_end"]["lo"]


def t_falls(n, _=None) -> str:
    c = n["claims"]["falls_with_r"]["methods"]
    steps = len(n["radius"]) - 1
    out = (f"| method | change r = {n['radius'][0]:g} to {n['radius'][-1]:g} | steps rising / falling "
           f"beyond the noise (of {steps}) | c_r falling / rising beyond the noise, r = {n['radius'][0]:g} "
           f"to {n['radius'][-1]:g} | holds |\n|---|---|---|---|---|\n")
    for a in _algs(n):
        m = c[a]
        if not _falls_computed(m):
            out += f"| {n['labels'][a]} | not computed yet | | | |\n"
            continue
        out += (f"| {n['labels'][a]} | {iv(m['end_to_end'])} | {m['steps_rising_beyond_noise']} / "
                f"{m['steps_falling_beyond_noise']} | {m['share_of_c_r_falling_beyond_noise']:.0%} / "
                f"{m['share_of_c_r_rising_beyond_noise']:.0%} | {'yes' if m['holds'] else 'no'} |\n")
    return out


def _rows(n, rows):
    out = _r_head(n, "quantity")
    for name, vals, digits in rows:
        out += f"| {name} | " + " | ".join(iv(x, digits) for x in vals) + " |\n"
    return out


def t_deadlock(n, _=None) -> str:
    c = n["claims"]["cbc_deadlock"]
    rows = [(f"CBC runs stalled (speed < {analysis.STALL:g} v0), all c_r", c["stalled_vs_r"], 3),
            ("CBC runs stalled at each cell's best c_r", c["stalled_at_best_c_r_vs_r"], 3),
            ("CBC mean speed / v0, all c_r", c["speed_over_v0_vs_r"], 2),
            ("CBC share of agent-steps braking (u = -v), all c_r", c["braking_share_of_agent_steps_vs_r"], 3)]
    if "orca_stalled_vs_r" in c:
        rows.append(("ORCA runs stalled, all c_r", c["orca_stalled_vs_r"], 3))
    return _rows(n, rows)


def t_stall_c(n, _=None) -> str:
    """CBC's stalled share against c_r (all r and l_r)."""
    c = n["claims"]["cbc_deadlock"]
    out = "| CBC c_r | " + " | ".join(f"{v:.2g}" for v in c["c_r"]) + " |\n|---|" + "---|" * len(c["c_r"]) + "\n"
    return out + "| runs stalled | " + " | ".join(f"{x['value']:.2f}" for x in c["stalled_vs_c_r"]) + " |\n"


def t_flock(n, _=None) -> str:
    c = n["claims"]["orca_flock"]
    return _rows(n, [("ORCA flock-like runs, all c_r", c["flock_vs_r"], 3),
                     ("ORCA flock-like runs at each cell's best c_r", c["flock_at_best_c_r_vs_r"], 3),
                     ("ORCA mean speed / v0, all c_r", c["speed_over_v0_vs_r"], 2)])


def t_scaling(n, _=None) -> str:
    c = n["claims"]["rise_fall_with_n"]
    out = ("| method | c_r rising then falling beyond the noise | point estimate | no interior peak "
           "beyond the noise | best lambda over c_r, by N |\n|---|---|---|---|---|\n")
    for a in _algs(n):
        if a not in c["methods"]:
            continue
        m = c["methods"][a]
        if not m["computed"]:
            out += f"| {n['labels'][a]} | not computed yet | | | |\n"
            continue
        by_n = "; ".join(f"N = {k}: {iv(x)}" for k, x in zip(m["N"], m["best_lam_vs_N"]))
        out += (f"| {n['labels'][a]} | {m['c_r_rise_then_fall_beyond_noise']} of {m['c_r_count']} | "
                f"{m['c_r_rise_then_fall_point_estimate']} of {m['c_r_count']} | "
                f"{m['c_r_no_interior_peak_beyond_noise']} of {m['c_r_count']} | {by_n} |\n")
    return out


def t_also(n, _=None) -> str:
    """Collisions per run (whole run and window, mean over every cell, c_r and seed) per method."""
    out = "| method | collisions per run | collisions in the window per run |\n|---|---|---|\n"
    for a in _algs(n):
        whole, window = n["collisions_per_run"][a], n["collisions_in_window_per_run"][a]
        if whole is None or whole != whole:  # JSON null or NaN: no cell computed yet
            out += f"| {n['labels'][a]} | not computed yet | |\n"
            continue
        out += f"| {n['labels'][a]} | {whole:.3g} | {window:.3g} |\n"
    return out


def _summary(n):
    """(claim, verdict, key number) of each claim."""
    c = n["claims"]
    beat = "; ".join(f"{n['labels'][k.split('>')[0]]}-{n['labels'][k.split('>')[1]]} {iv(v)}"
                     for k, v in c["beat"]["pairs"].items())
    falls = "; ".join(f"{n['labels'][a]} {iv(c['falls_with_r']['methods'][a]['end_to_end'])}" for a in _algs(n))
    d = c["cbc_deadlock"]
    dead = (f"stalled {iv(d['stalled_vs_r'][0], 3)} at r = {n['radius'][0]:g}, "
            f"{iv(d['stalled_vs_r'][-1], 3)} at r = {n['radius'][-1]:g}")
    f = c["orca_flock"]
    flock = (f"flock-like {iv(f['flock_vs_r'][0], 3)} at r = {n['radius'][0]:g}, "
             f"{iv(f['flock_vs_r'][-1], 3)} at r = {n['radius'][-1]:g}; speed {iv(f['speed_over_v0_vs_r'][-1])} v0")
    s = c["rise_fall_with_n"]["methods"]
    scal = "; ".join(f"{n['labels'][a]} {s[a]['c_r_rise_then_fall_beyond_noise']} of {s[a]['c_r_count']} c_r"
                     if s[a]["computed"] else f"{n['labels'][a]} not computed yet" for a in _algs(n) if a in s)
    return [("ORCA and CBC beat Potential and Gyro", c["beat"]["verdict"], beat),
            ("lambda falls with r for all four", c["falls_with_r"]["verdict"], falls),
            ("CBC deadlocks at large r", d["verdict"], dead),
            ("ORCA forms flocks at large r", f["verdict"], flock),
            ("lambda rises then falls with N for many c_r", c["rise_fall_with_n"]["verdict"], scal)]


def t_verdicts(n, _=None) -> str:
    out = "| claim | verdict | numbers (95% seed-bootstrap interval) |\n|---|---|---|\n"
    for claim, v, nums in _summary(n):
        out += f"| {claim} | **{v}** | {nums} |\n"
    return out


def _grid_line(n):
    lengths = ", ".join(f"{n['labels'][a]} {n['run_lengths'][a]['t_end']:g} s"
                        for a in _algs(n))
    window = sorted({v["window"] for v in n["run_lengths"].values()})
    return (f"{lengths}; window {'/'.join(f'{w:g}' for w in window)} s; {n['seeds']} seeds, "
            f"{n['c_r_values']} c_r, r {{{', '.join(f'{r:g}' for r in n['radius'])}}}, "
            f"l_r {{{', '.join(f'{l:.3g}' for l in n['sensing'])}}}")


def t_compare(n, quick) -> str:
    """The same verdicts from a second store (first columns: quick's short runs, or any other grid)
    and from this store."""
    other = quick["grid"]
    out = (f"| claim | {other}: verdict | {other}: numbers | {n['grid']}: verdict | {n['grid']}: numbers |\n"
           "|---|---|---|---|---|\n")
    out += f"| grid | | {_grid_line(quick)} | | {_grid_line(n)} |\n"
    for (claim, vq, nq), (_, vp, np_) in zip(_summary(quick), _summary(n)):
        out += f"| {claim} | {vq} | {nq} | {vp} | {np_} |\n"
    return out


def t_common(n, quick) -> str:
    """Best lambda at the cells both grids hold (same r, same l_r), a second store (quick, or any
    other grid) against this store."""
    def cells(m):
        return {(a, c["radius"], round(c["sensing"], 6)): c for a in _algs(m) for c in m["best_lambda"]["cells"][a]}

    cq, cp = cells(quick), cells(n)
    keys = sorted(set(cq) & set(cp), key=lambda k: (ORDER.index(k[0]), k[1], k[2]))
    other = quick["grid"]
    out = (f"| method | r | l_r | {other}: best lambda | {other}: best c_r | {n['grid']}: best lambda | "
           f"{n['grid']}: best c_r |\n|---|---|---|---|---|---|---|\n")
    for k in keys:
        q, p = cq[k], cp[k]
        out += (f"| {n['labels'][k[0]]} | {k[1]:g} | {k[2]:g} | {iv(q)} | {q['best_c_r']:.3g} | {iv(p)} | "
                f"{p['best_c_r']:.3g} |\n")
    return out


def _replay_row(name, s) -> str:
    return (f"| {name} | {s['cells']} | {s['budget']:.1%} | {s['regret_mean']:.4f} | {s['regret_p95']:.3f} | "
            f"{s['figure5_error']:.4f} ({s['figure5_error_worst_split']:.4f}) | {s['within_0_02']:.1%} |")


def t_replay(n, old=None) -> str:
    """The tuner's held-out yardstick from ``tiring tune --replay ... --json`` output: every cell
    and each method (and, given a second such file, the same rows for it, e.g. an older method)."""
    part = f"partial: {n['cells']} of {n['grid_cells']} cells" if n["partial"] else f"all {n['cells']} cells"
    head = (f"| {n['grid']}, {part}, {n['splits']} splits, budget {n['budget_limit']:g} "
            f"({n['store_share']:.1%} of the store's) | cells | budget | regret mean | regret p95 | "
            f"Figure 5 error (worst split) | within 0.02 (old) |\n|---|---|---|---|---|---|---|\n")
    rows = []
    for s in (n,) + ((old,) if old else ()):
        tag = f"v{s.get('method_version', 4)} "  # the method's version (recorded from version 5 on)
        rows.append(_replay_row(f"{tag}all methods", s))
        rows += [_replay_row(f"{tag}{a}", v) for a, v in s["per_algorithm"].items()]
    rows += [f"| rule `{k}` | {n['cells']} | | {v['regret_mean']:.4f} | {v['regret_p95']:.3f} | "
             f"{v['figure5_error']:.4f} | {v['within_0_02']:.1%} |" for k, v in n["references"].items()]
    return head + "\n".join(rows) + "\n"


def t_tuned(n, lite) -> str:
    """A tune store at the paper's c_r resolution (``tuned`` numbers) beside a sweep store of the
    same cells at a coarse one (``numbers``), claim by claim: the parts read at each cell's best
    (sweep) or tuned (tune store) c_r, with Figure 7's best lambda (Figure 5: ``t_tuned_fig5``)."""
    out = (f"| claim, at the best c_r | {lite['grid']} ({lite['c_r_values']} c_r, exhaustive): verdict | numbers | "
           f"{n['grid']} ({n['c_r_values']} c_r, tuned): verdict | numbers |\n|---|---|---|---|---|\n")
    cl, ct = lite["claims"], n["claims"]
    pairs = lambda c: "; ".join(f"{k.replace('>', ' - ')} {iv(v)}" for k, v in c["pairs"].items())  # noqa: E731
    out += (f"| 1. ORCA and CBC beat Potential and Gyro | {cl['beat']['verdict']} | {pairs(cl['beat'])} | "
            f"{ct['beat']['verdict']} | {pairs(ct['beat'])} |\n")
    for a in _algs(n):
        fl, ft = cl["falls_with_r"]["methods"].get(a), ct["falls_with_r"]["methods"][a]
        if fl is None:
            continue
        word = lambda m: ("holds" if m["holds"] else "does not hold") if _falls_computed(m) else "not computed yet"  # noqa: E731
        out += (f"| 2. lambda falls with r: {n['labels'][a]} | {word(fl)} | {iv(fl['end_to_end'])} | "
                f"{word(ft)} | {iv(ft['end_to_end'])} |\n")
    for key, name, label in (("cbc_deadlock", "stalled_at_best_c_r", "3. CBC deadlocks at large r: share stalled"),
                             ("orca_flock", "flock_at_best_c_r", "4. ORCA flocks at large r: share of flocks")):
        a, b = cl[key], ct[key]
        if f"{name}_vs_r" not in b:
            continue
        row = lambda c: " / ".join(f"{x['value']:.2f}" for x in c[f"{name}_vs_r"])  # noqa: E731
        out += (f"| {label} (per r) | {a['verdict_at_best_c_r']} | {row(a)}; change "
                f"{iv(a[f'{name}_change_largest_minus_smallest_r'])} | {b['verdict_at_best_c_r']} | {row(b)}; "
                f"change {iv(b[f'{name}_change_largest_minus_smallest_r'])} |\n")
    fn = ct["rise_fall_with_n"]
    for a, m in fn["methods"].items():
        ml = cl["rise_fall_with_n"]["methods"].get(a, {})
        if not m.get("computed") or not ml.get("computed"):
            continue
        curve = lambda xs: " / ".join(f"{x['value']:.2f}" for x in xs)  # noqa: E731
        out += (f"| 5. Figure 7, best lambda vs N = {', '.join(str(k) for k in m['N'])}: {n['labels'][a]} | | "
                f"{curve(ml['best_lam_vs_N'])} | | {curve(m['lam_at_tuned_c_r_vs_N'])}; rise then fall "
                f"{iv(m['rise_then_fall'])} |\n")
    return out


def t_tuned_fig5(n, lite) -> str:
    """Figure 5 of a tune store (``tuned`` numbers) beside a sweep store's (``numbers``): per method
    and r the best lambda averaged over l_r, with how many l_r cells have a run answer."""
    out = (f"| Figure 5: best lambda (mean over l_r) | r | {lite['grid']}: lambda | {n['grid']}: lambda | "
           f"{n['grid']}: l_r cells with a run answer | difference |\n|---|---|---|---|---|---|\n")
    for a in _algs(n):
        for k, r in enumerate(n["radius"]):
            if r not in lite["radius"]:
                continue
            x, y = lite["best_lambda"]["vs_r"][a][lite["radius"].index(r)], n["best_lambda"]["vs_r"][a][k]
            cells = sum(1 for c in n["best_lambda"]["cells"][a] if c["radius"] == r and c["value"] == c["value"])
            out += (f"| {n['labels'][a]} | {r:g} | {iv(x)} | {iv(y)} | {cells} of {len(n['sensing'])} | "
                    f"{y['value'] - x['value']:+.3f} |\n")
    return out


def t_replay_rules(n, _=None) -> str:
    """Per method, the tuner beside the rules that need no tuner (``references``), from a replay's
    JSON: regret mean / p95 / Figure 5 error of each."""
    names = list(n["references"])
    out = (f"| {n['grid']}, budget {n['budget_limit']:g}: regret mean / p95 / Figure 5 error | cells | tuner | "
           + " | ".join(f"`{k}`" for k in names) + " |\n|---|---|---|" + "---|" * len(names) + "\n")
    three = lambda v: f"{v['regret_mean']:.3f} / {v['regret_p95']:.3f} / {v['figure5_error']:.3f}"  # noqa: E731
    for a, v in n["per_algorithm"].items():
        out += (f"| {a} | {v['cells']} | {three(v)} | "
                + " | ".join(three(v["references"][k]) for k in names) + " |\n")
    return out


def t_heldout(n, cells=None) -> str:
    """results/heldout_check.py's runs: Figure 7's cells (and with a second file single cells) at
    the tuned and at the sweep's best c_r, both on seeds neither store ran."""
    seeds = f"{n['held_out_seeds'][0]}-{n['held_out_seeds'][-1]}"
    out = (f"| method | N | tuned c_r | sweep's best c_r | held-out lambda (seeds {seeds}), tuned | "
           f"sweep's best | tuned - sweep (paired) |\n|---|---|---|---|---|---|---|\n")
    for alg, m in n["methods"].items():
        for k, N in enumerate(m["N"]):
            out += (f"| {alg} | {N} | {m['tuned']['c_r'][k]:.4g} | {m['sweep']['c_r'][k]:.4g} | "
                    f"{iv(m['tuned']['lam_vs_N'][k])} | {iv(m['sweep']['lam_vs_N'][k])} | "
                    f"{iv(m['tuned_minus_sweep'][k])} |\n")
        out += (f"| {alg} | rise then fall | | | {iv(m['tuned']['rise_then_fall'])} | "
                f"{iv(m['sweep']['rise_then_fall'])} | |\n")
    for c in (cells or {}).get("cells", []):
        out += (f"| {c['algorithm']} (r = {c['radius']:g}, l_r = {c['sensing']:g}) | {c['n_agents']} | "
                f"{c['tuned']['c_r']:.4g} | {c['sweep']['c_r']:.4g} | {iv(c['tuned']['lam'])} | "
                f"{iv(c['sweep']['lam'])} | {iv(c['tuned_minus_sweep'])} |\n")
    return out


TABLES = {"verdicts": t_verdicts, "best": t_best, "beat": t_beat, "falls": t_falls,
          "deadlock": t_deadlock, "stall_c": t_stall_c, "flock": t_flock, "scaling": t_scaling, "also": t_also, "compare": t_compare,
          "common": t_common, "replay": t_replay, "replay_rules": t_replay_rules,
          "tuned": t_tuned, "tuned_fig5": t_tuned_fig5, "heldout": t_heldout}


def _load(path):
    return json.loads(Path(path).read_text())


def _table_commands(lines):
    """(command match, first and end line of the table after it) for each table command in lines."""
    import re

    pattern = re.compile(r"python results/analyze\.py table (\w+) (\S+?\.json)(?: (\S+?\.json))?")
    for k, line in enumerate(lines):
        m = pattern.search(line)
        if not m or m.group(1) not in TABLES:
            continue
        j = k + 1
        while j < len(lines) and lines[j].strip() == "":
            j += 1
        end = j
        while end < len(lines) and lines[end].startswith("|"):
            end += 1
        yield k, m, j, end


def _table_now(m) -> list[str]:
    other = _load(m.group(3)) if m.group(3) else None
    return TABLES[m.group(1)](_load(m.group(2)), other).rstrip("\n").splitlines()


def check(report) -> int:
    """Every markdown table in the report that follows a line with a ``table`` command equals what
    that command prints now; prints each table that differs and returns how many."""
    lines = Path(report).read_text().splitlines()
    bad = checked = 0
    for k, m, start, end in _table_commands(lines):
        checked += 1
        if lines[start:end] != _table_now(m):
            bad += 1
            print(f"line {k + 1}: the table after '{m.group(0)}' differs from its output")
    print(f"{checked} tables checked, {bad} differ")
    return bad


def fill(report) -> int:
    """Replace every table that follows a ``table`` command in the report by that command's output."""
    lines = Path(report).read_text().splitlines()
    for k, m, start, end in reversed(list(_table_commands(lines))):
        lines[start:end] = _table_now(m) + ([] if start < end else [""])
    Path(report).write_text("\n".join(lines) + "\n")
    return 0


def main(argv):
    if len(argv) >= 3 and argv[0] == "numbers":
        out = analysis.analyse(argv[1])
        Path(argv[2]).write_text(json.dumps(out, indent=1) + "\n")
        return 0
    if len(argv) == 3 and argv[0] == "tuned":
        Path(argv[2]).write_text(json.dumps(analysis.analyse_tuned(argv[1]), indent=1) + "\n")
        return 0
    if len(argv) == 4 and argv[0] == "tune":
        Path(argv[3]).write_text(json.dumps(analysis.compare_tune(argv[1], argv[2]), indent=1) + "\n")
        return 0
    if len(argv) >= 3 and argv[0] == "table" and argv[1] in TABLES:
        print(TABLES[argv[1]](_load(argv[2]), _load(argv[3]) if len(argv) > 3 else None), end="")
        return 0
    if len(argv) == 2 and argv[0] == "check":
        return 1 if check(argv[1]) else 0
    if len(argv) == 2 and argv[0] == "fill":
        return fill(argv[1])
    print(__doc__, file=sys.stderr)
    print(f"tables: {', '.join(TABLES)}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
