"""``tiring status STORE``: completion per algorithm of a sweep store, its measured rates, the
writers active now and (reading every chunk back) its damaged cells; of a tune store
(``tune_status``), its answered cells, simulations against the budget and confirmed answers.
Never starts Taichi.

``status`` returns the report as a dict, ``status_text`` as the text the command prints.
"""
from __future__ import annotations

import os

import numpy as np

from . import store as store_mod
from .errors import ConfigError
from .progress import hms


def _read_cell_array(zg, name: str, dtype, fill):
    """A per-cell array read algorithm by algorithm: (values, algorithms whose chunk is damaged,
    read as ``fill``)."""
    arr = zg[name]
    out = np.full(arr.shape, fill, dtype=dtype)
    bad = []
    for a in range(arr.shape[0]):
        try:
            out[a] = np.asarray(arr[a], dtype=dtype)
        except Exception:  # noqa: BLE001 - a damaged chunk (checksum or decoding)
            bad.append(a)
    return out, bad


def status(store, *, verify: bool = True) -> dict:
    """Completion per algorithm, the measured rates and (``verify``: every chunk read) the damaged
    cells of a sweep store. Never starts Taichi; damaged cells count as not done."""
    import zarr

    from . import integrity
    from .claims import active_writers

    attrs = store_mod.check_store(store)
    if attrs.get("tiring_kind") == "tune":
        return tune_status(store, attrs, verify=verify)
    if attrs.get("tiring_kind", store_mod.KIND) != store_mod.KIND:
        raise ConfigError(f"store: {os.fspath(store)!r} is a tiring {attrs.get('tiring_kind')} store, "
                          f"not a sweep")
    writers = active_writers(os.fspath(store))  # as of now, before the (slow) chunk scan
    zg = zarr.open_group(os.fspath(store), mode="r")
    dmg = integrity.scan(zg) if verify else integrity.Damage()
    sel, bad_sel = _read_cell_array(zg, "selected", bool, True)
    done, bad_done = _read_cell_array(zg, "done", bool, False)
    secs, bad_secs = _read_cell_array(zg, "task_seconds", np.float64, np.nan)
    fin, bad_fin = _read_cell_array(zg, "finished_at", np.float64, np.nan)
    for name, bad in (("selected", bad_sel), ("done", bad_done), ("task_seconds", bad_secs),
                      ("finished_at", bad_fin)):
        if bad:
            dmg.cell_blocks[name] = sorted(set(dmg.cell_blocks.get(name, [])) | set(bad))
    done &= sel
    if not verify:  # cheap without reading the metrics: a done mark without its finished_at
        dmg.unfinished = [tuple(int(i) for i in c) for c in np.argwhere(done & ~np.isfinite(fin))]
    for cell in dmg.lost_cells():
        done[cell] = False
    try:
        algs = [str(a) for a in np.asarray(zg["algorithm"][...])]
    except Exception:  # noqa: BLE001 - damaged: the grid in the attributes names them
        algs = list(attrs["grid"]["algorithms"])
    out = _completion(zg, algs, attrs, sel=sel, done=done, secs=secs, fin=fin)
    out.update(store=os.fspath(store), verified=verify,
               damaged=integrity.describe_damage(zg, dmg) if dmg else [],
               damaged_cells=len(dmg.lost_cells()), checksums=integrity.has_checksums(zg),
               writers=writers)
    out["provenance"] = list(attrs.get("provenance", []))
    return out


def _completion(zg, algs, attrs, *, sel, done, secs, fin) -> dict:
    """Counts, seconds, rates and ETA per algorithm from the per-cell arrays [A, M, R, L]:
    ``sel`` selected, ``done`` finished (bool), ``secs`` engine seconds, ``fin`` finish times."""
    C = int(zg["caut_index"].shape[0])
    Z = int(zg["seed"].shape[0])
    per_alg = {}
    sims_cell = np.zeros(sel.shape)
    for a, alg in enumerate(algs):
        per = Z if alg == "none" else C * Z
        sims_cell[a] = per
        n_sel, n_done = int(sel[a].sum()), int(done[a].sum())
        per_alg[alg] = {"cells": n_sel, "cells_done": n_done, "simulations": n_sel * per,
                        "simulations_done": n_done * per,
                        "seconds": float(np.nansum(np.where(done[a], secs[a], np.nan))) if n_done else 0.0}
    total = sum(v["simulations"] for v in per_alg.values())
    sims_done = sum(v["simulations_done"] for v in per_alg.values())
    compute = float(np.nansum(np.where(done, secs, 0.0)))
    rate_compute = sims_done / compute if compute > 0 else None
    # wall-clock rate of the most recent session that finished cells
    rate_wall, session = None, None
    for s in reversed(attrs.get("sessions", [])):
        in_s = done & (fin >= float(s.get("started", 0)))
        if in_s.any():
            span = float(np.nanmax(np.where(in_s, fin, np.nan))) - float(s["started"])
            n = float((sims_cell * in_s).sum())
            rate_wall = n / span if span > 0 else None
            session = s
            break
    return {
        "grid": attrs.get("grid_name"),
        "fingerprint": attrs.get("fingerprint"),
        "tiring_version": attrs.get("tiring_version"),
        "precision": attrs.get("precision"),
        "arch": attrs.get("arch"),
        "backend": attrs.get("backend"),
        "algorithms": per_alg,
        "cells": int(sel.sum()),
        "cells_done": int(done.sum()),
        "simulations": total,
        "simulations_done": sims_done,
        "complete": total == sims_done,
        "compute_seconds": compute,
        "rate_per_compute_second": rate_compute,
        "rate_wall": rate_wall,
        "last_session": session,
        "eta_seconds": _eta(per_alg, total - sims_done, rate_compute, rate_wall),
    }


def _eta(per_alg, remaining, rate_compute, rate_wall):
    """Each algorithm's remaining simulations at its own measured engine seconds per simulation
    (methods differ a lot in cost), sped up by the parallelism of the last run."""
    if remaining == 0:
        return 0.0
    if not rate_compute:
        return None
    parallel = (rate_wall / rate_compute) if rate_wall else 1.0
    need = 0.0
    for v in per_alg.values():
        left = v["simulations"] - v["simulations_done"]
        per_sim = (v["seconds"] / v["simulations_done"]) if v["simulations_done"] and v["seconds"] > 0 \
            else 1.0 / rate_compute
        need += left * per_sim
    return need / max(parallel, 1e-9)


def tune_status(store, attrs: dict, *, verify: bool = True) -> dict:
    """A tune store's state per algorithm: cells answered (its search ended) of those selected,
    simulations run against the budget's cap (``tuning.driver.cap``) and, beyond it, the
    confirming ones (``tiring tune --confirm``), answers measured on every tuning seed, and the
    engine seconds recorded (``task_seconds``; NaN in stores tuned before it was written).
    ``verify`` reads every array back; an array a damaged chunk stops is named in ``damaged``."""
    import zarr

    from .tuning.driver import cap_for

    zg = zarr.open_group(os.fspath(store), mode="r")
    damaged = []
    def read(name, dtype, fill):  # noqa: E306
        values, bad = _read_cell_array(zg, name, dtype, fill)
        damaged.extend(f"{name}: algorithm {a}" for a in bad)
        return values
    sel, done = read("selected", bool, True), read("done", bool, False)
    best_seeds, searched = read("best_seeds", np.float64, np.nan), read("simulations", np.float64, np.nan)
    secs = read("task_seconds", np.float64, np.nan)
    C, Zt = int(zg["caut_index"].shape[0]), int(attrs.get("tuning_seeds", zg["seed"].shape[0]))
    budget = float(attrs.get("budget", np.nan))
    if verify:
        for name in sorted(n for n in zg.array_keys() if n.endswith("_eval") and n != "lam_eval"):
            read(name, np.float64, np.nan)
    run = np.isfinite(read("lam_eval", np.float64, np.nan)).sum(axis=(-2, -1))  # [A, M, R, L]
    done &= sel
    algs = list(attrs["grid"]["algorithms"])
    per_alg = {}
    for a, alg in enumerate(algs):
        cells = int(sel[a].sum())
        search = int(np.nansum(np.where(done[a], searched[a], np.nan)))  # the answered cells' search
        per_alg[alg] = {"cells": cells, "cells_answered": int(done[a].sum()),
                        "answers_confirmed": int((done[a] & (best_seeds[a] >= Zt)).sum()),
                        "simulations": int(run[a][sel[a]].sum()),
                        "cap": cap_for(cells, C, Zt, budget) if np.isfinite(budget) else None,
                        "confirming_simulations": int(run[a][done[a]].sum()) - search,
                        "seconds": float(np.nansum(secs[a][sel[a]])) if np.isfinite(secs[a][sel[a]]).any()
                        else None}
    return {"kind": "tune", "store": os.fspath(store), "grid": attrs.get("grid_name"),
            "fingerprint": attrs.get("fingerprint"), "tiring_version": attrs.get("tiring_version"),
            "precision": attrs.get("precision"), "arch": attrs.get("arch"),
            "budget": budget, "tuning_seeds": Zt, "c_r_values": C, "algorithms": per_alg,
            "cells": int(sel.sum()), "cells_answered": int(done.sum()),
            "complete": bool(done.sum() == sel.sum()), "verified": verify, "damaged": damaged}


def _tune_status_text(s: dict) -> str:
    lines = [f"{s['store']}: tune store of grid {s['grid']!r} (fingerprint {str(s['fingerprint'])[:12]}), "
             f"{s['precision']}, arch {s['arch']}, tiring {s['tiring_version']}; budget {s['budget']:g} "
             f"of {s['c_r_values']} c_r on the first {s['tuning_seeds']} seeds",
             f"{'algorithm':<12}{'answered':>12}{'simulations / cap':>22}{'confirming':>12}"
             f"{'confirmed':>12}{'engine':>10}"]
    for alg, v in s["algorithms"].items():
        lines.append(f"{alg:<12}{v['cells_answered']:>5,}/{v['cells']:<6,}{v['simulations'] - v['confirming_simulations']:>11,}"
                     f"/{format(v['cap'], ',') if v['cap'] is not None else '?':<10}{v['confirming_simulations']:>12,}"
                     f"{v['answers_confirmed']:>6,}/{v['cells_answered']:<5,}"
                     f"{hms(v['seconds']) if v['seconds'] is not None else 'not kept':>10}")
    if s["damaged"]:
        lines.append("DAMAGED (rerun the tune with --overwrite to recompute):")
        lines.extend(f"  {d}" for d in s["damaged"])
    elif s["verified"]:
        lines.append("every array read back intact")
    left = s["cells"] - s["cells_answered"]
    lines.append("complete" if s["complete"] else
                 f"remaining: {left:,} cells to answer; the same `tiring tune` command resumes it")
    return "\n".join(lines)


def status_text(store, *, verify: bool = True) -> str:
    """``tiring status STORE``: completion per algorithm, the measured rate and any damaged
    cells, as text."""
    s = status(store, verify=verify)
    if s.get("kind") == "tune":
        return _tune_status_text(s)
    lines = [f"{s['store']}: grid {s['grid']!r} (fingerprint {str(s['fingerprint'])[:12]}), "
             f"{s['precision']}, arch {s['arch']}"
             + (f" ({s['backend']})" if s.get("backend") else "") + f", tiring {s['tiring_version']}",
             f"{'algorithm':<12}{'cells':>14}{'simulations':>24}{'done':>9}{'compute':>12}"]
    for alg, v in s["algorithms"].items():
        pct = 100.0 * v["simulations_done"] / v["simulations"] if v["simulations"] else 100.0
        lines.append(f"{alg:<12}{v['cells_done']:>6,}/{v['cells']:<7,}"
                     f"{v['simulations_done']:>12,}/{v['simulations']:<11,}{pct:>8.1f}%"
                     f"{hms(v['seconds']):>12}")
    pct = 100.0 * s["simulations_done"] / s["simulations"] if s["simulations"] else 100.0
    lines.append(f"{'total':<12}{s['cells_done']:>6,}/{s['cells']:<7,}"
                 f"{s['simulations_done']:>12,}/{s['simulations']:<11,}{pct:>8.1f}%"
                 f"{hms(s['compute_seconds']):>12}")
    if s["rate_wall"]:
        ex = (s["last_session"] or {}).get("executor", "")
        lines.append(f"rate: {s['rate_wall']:,.1f} simulations/s wall clock (last run, {ex})")
    if s["rate_per_compute_second"]:
        lines.append(f"      {s['rate_per_compute_second']:,.1f} simulations per engine second "
                     f"(one executor)")
    for w in s["writers"]:
        lines.append(f"writing now: {w['host']} pid {w['pid']} ({w['tasks']} tasks claimed)")
    lines.extend(provenance_lines(s["provenance"]))
    if s["damaged"]:
        lines.append(f"DAMAGED ({s['damaged_cells']} cells; rerun the sweep to recompute them):")
        lines.extend(f"  {line}" for line in s["damaged"])
    elif s["verified"]:
        lines.append("every chunk read back intact" + ("" if s["checksums"] else
                     " (this store has no checksums: only chunks zstd cannot decode show as damaged)"))
    if s["complete"]:
        lines.append("complete")
    else:
        lines.append(f"remaining: {s['simulations'] - s['simulations_done']:,} simulations, "
                     f"ETA {hms(s['eta_seconds'])} at the measured rates")
    return "\n".join(lines)


MACHINE_KEYS = ("host", "cpu")
VERSION_KEYS = ("tiring_version", "tiring_commit", "taichi_version")


def provenance_lines(records: list) -> list[str]:
    """``tiring status``'s lines on what computed the store's tasks, and whether it mixes
    machines (host, CPU) or versions (tiring, its commit, Taichi) or backends."""
    if not records:
        return []
    lines = []
    for p in records:
        lines.append(f"computed by: {p.get('host')} ({p.get('cpu')}), tiring {p.get('tiring_version')}"
                     f" ({p.get('tiring_commit') or 'no commit'}), taichi {p.get('taichi_version')}, "
                     f"{p.get('arch')}, {p.get('precision')}: {len(p.get('tasks', []))} tasks")
    for what, keys in (("machines", MACHINE_KEYS), ("versions", VERSION_KEYS),
                       ("backends", ("arch", "precision"))):
        kinds = {tuple(p.get(k) for k in keys) for p in records}
        if len(kinds) > 1:
            lines.append(f"MIXED {what}: {len(kinds)} different ({', '.join(keys)}); values may "
                         f"differ in the last bits between them (README \"Reproducibility\")")
    return lines
