"""Damaged chunks of a sweep store: finding them, naming them, and making a rerun repair them.

Every array of a store made by this tiring ends its codecs with a crc32c checksum of the
compressed chunk, so a damaged chunk file raises on read instead of decoding to garbage; in older
stores (no checksum) a damaged chunk is found when zstd cannot decompress it.

zarr deletes chunks equal to the fill value (NaN), so a missing chunk file alone is not damage;
but a done cell always has finite values in every metric but ``min_distance`` (NaN for r = 0,
where nothing collides): a done cell whose chunk of such a metric is missing or all NaN has lost
its values, and so has a cell marked done without a ``finished_at`` (written before ``done``).
Both count as damaged: named by ``tiring status`` and recomputed by a rerun.

What a damaged chunk costs, by array (docs/STORE_LAYOUT.md):
- a metric (one chunk per cell): that cell's values; the rerun recomputes the cell;
- ``done`` (one chunk per algorithm): rebuilt from ``finished_at``, which is written after a cell's
  results and before its ``done`` mark, so a finite ``finished_at`` proves the cell complete;
  where ``finished_at`` is damaged too, the algorithm's cells are recomputed;
- ``task_seconds`` or ``finished_at``: the timings of that algorithm's cells, rewritten as NaN
  (their results are intact);
- ``selected`` and the coordinates: pure functions of the grid, rewritten from it.

Nothing here imports Taichi.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from .errors import DamagedStoreError
from .result import METRICS


def metric_names(group) -> tuple:
    """The per-simulation arrays of an open sweep store: METRICS and what its ``metrics``
    attribute adds (a plug-in's counters, a rule's window metrics; older stores have none)."""
    extra = tuple(m for m in group.attrs.get("metrics", ()) if m not in METRICS)
    return METRICS + tuple(m for m in extra if m in group)


CELL_ARRAY_NAMES = ("selected", "done", "task_seconds", "finished_at")
COORDINATE_NAMES = ("algorithm", "n_agents", "radius", "sensing", "caut_index", "seed",
                    "cautiousness", "dt", "delay_steps", "effective_delay", "t_end", "window")


@dataclass
class Damage:
    """The damaged chunks of a store.

    cells:       {(a, m, r, l): [metric names]} done cells whose metric chunks are damaged
    cell_blocks: {array name: [algorithm indices]} damaged chunks of the per-cell arrays
    coordinates: names of damaged coordinate arrays
    empty:       {(a, m, r, l): [metric names]} done cells whose chunks are missing or all NaN
    unfinished:  [(a, m, r, l)] cells marked done without a finished_at
    """

    cells: dict = field(default_factory=dict)
    cell_blocks: dict = field(default_factory=dict)
    coordinates: list = field(default_factory=list)
    empty: dict = field(default_factory=dict)
    unfinished: list = field(default_factory=list)

    def __bool__(self) -> bool:
        return bool(self.cells or self.cell_blocks or self.coordinates or self.empty
                    or self.unfinished)

    def lost_cells(self) -> set:
        """Every done cell this damage makes not done."""
        return set(self.cells) | set(self.empty) | set(self.unfinished)


MAY_BE_ALL_NAN = ("min_distance",)  # NaN in every simulation of a cell with r = 0


def has_checksums(group) -> bool:
    """Whether the store's metric chunks carry a crc32c checksum (stores made before it do not)."""
    codecs = group["lam"].metadata.codecs if "lam" in group else ()
    return any(type(c).__name__ == "Crc32cCodec" for c in codecs)


def _reads(arr, key=Ellipsis) -> bool:
    try:
        arr[key]
    except Exception:  # noqa: BLE001 - a checksum, zstd or shape error: the chunk is unreadable
        return False
    return True


def _damaged_cells_of(arr, a: int) -> list[tuple]:
    """(m, r, l) of the damaged chunks of metric ``arr`` in algorithm ``a``."""
    if _reads(arr, a):
        return []
    _, M, R, L = arr.shape[:4]
    return [(m, r, l) for m in range(M) for r in range(R) for l in range(L)
            if not _reads(arr, (a, m, r, l))]


def scan(group) -> Damage:
    """Read every chunk of the zarr group ``group`` of a sweep store; report what is damaged.
    A damaged metric chunk counts only in a done cell (any other is recomputed anyway)."""
    dmg = Damage()
    dmg.coordinates = [n for n in COORDINATE_NAMES if n in group and not _reads(group[n])]
    A = int(group["done"].shape[0])
    for name in CELL_ARRAY_NAMES:
        bad = [a for a in range(A) if not _reads(group[name], a)]
        if bad:
            dmg.cell_blocks[name] = bad
    done = np.zeros(group["done"].shape, dtype=bool)
    for a in range(A):
        if a not in dmg.cell_blocks.get("done", []):
            done[a] = np.asarray(group["done"][a], dtype=bool)
    for name in metric_names(group):  # plug-ins' counters and rules' metrics too
        for a in range(A):
            for m, r, l in _damaged_cells_of(group[name], a):
                if done[a, m, r, l]:
                    dmg.cells.setdefault((a, m, r, l), []).append(name)
    _scan_lost_values(group, done, dmg)
    return dmg


def _scan_lost_values(group, done: np.ndarray, dmg: Damage) -> None:
    """Done cells whose metric chunks are missing or all NaN, or without a finished_at."""
    for a in range(done.shape[0]):
        if not done[a].any():
            continue
        if a not in dmg.cell_blocks.get("finished_at", []):
            fin = np.asarray(group["finished_at"][a], dtype=np.float64)
            dmg.unfinished.extend((a, *map(int, c)) for c in np.argwhere(done[a] & ~np.isfinite(fin)))
        for name in METRICS:
            if name in MAY_BE_ALL_NAN:
                continue
            try:
                values = np.asarray(group[name][a], dtype=np.float64)  # [M, R, L, C, Z]
            except Exception:  # noqa: BLE001 - damaged: already named cell by cell
                continue
            empty = done[a] & np.all(np.isnan(values), axis=(-2, -1))
            for c in np.argwhere(empty):
                cell = (a, *map(int, c))
                if name not in dmg.cells.get(cell, []):
                    dmg.empty.setdefault(cell, []).append(name)


def _cell_names(group) -> tuple:
    """The coordinate values of each dimension (indices where a coordinate is unreadable)."""
    out = []
    for name in ("algorithm", "n_agents", "radius", "sensing"):
        try:
            values = [v.item() if hasattr(v, "item") else v for v in np.asarray(group[name][...])]
        except Exception:  # noqa: BLE001 - damaged itself: fall back to indices
            values = None
        out.append(values)
    return tuple(out)


def cell_text(names: tuple, cell: tuple) -> str:
    """'(algorithm='cbc', n_agents=20, radius=0.05, sensing=1.0)' for cell (a, m, r, l)."""
    parts = []
    for dim, values, i in zip(("algorithm", "n_agents", "radius", "sensing"), names, cell):
        if values is None:
            parts.append(f"{dim} index {i}")
        else:
            v = values[i]
            parts.append(f"{dim}={v!r}" if isinstance(v, str) else f"{dim}={v:g}")
    return "(" + ", ".join(parts) + ")"


def describe_damage(group, dmg: Damage, *, limit: int = 20) -> list[str]:
    """One line per damaged chunk (at most ``limit`` cells, then a count)."""
    names = _cell_names(group)
    algs = names[0]
    lines = [f"array {n!r} is damaged (rewritten from the grid by a rerun)" for n in dmg.coordinates]
    for name, blocks in dmg.cell_blocks.items():
        for a in blocks:
            alg = algs[a] if algs is not None else f"index {a}"
            lines.append(f"array {name!r} is damaged for algorithm {alg!r} ({_BLOCK_COST[name]})")
    cells = sorted(dmg.lost_cells())
    for cell in cells[:limit]:
        what = []
        if cell in dmg.cells:
            what.append("damaged " + ", ".join(repr(n) for n in dmg.cells[cell]))
        if cell in dmg.empty:
            what.append("no values in " + ", ".join(repr(n) for n in dmg.empty[cell])
                        + " (chunk missing or all NaN)")
        if cell in dmg.unfinished:
            what.append("marked done without finished_at")
        lines.append(f"cell {cell_text(names, cell)}: {'; '.join(what)} (a rerun recomputes it)")
    if len(cells) > limit:
        lines.append(f"... and {len(cells) - limit} more damaged cells")
    return lines


_BLOCK_COST = {
    "done": "a rerun rebuilds it from finished_at, recomputing what that cannot prove done",
    "task_seconds": "its cells' timings are lost; a rerun rewrites them as NaN",
    "finished_at": "its cells' timings are lost; a rerun rewrites them as NaN",
    "selected": "a rerun rewrites it from the grid",
}


def repair(group, grid, dmg: Damage, coords: dict) -> int:
    """Make a rerun recompute exactly what ``dmg`` lost and rewrite what the grid determines
    (``coords``: ``tiring.store.coordinates(grid)``). Call under the store's lock. Returns the
    number of done cells that become not done."""
    for name in dmg.coordinates:
        group[name][...] = np.asarray(coords[name][0])
    blocks = dmg.cell_blocks
    lost = 0
    for a in blocks.get("selected", []):
        group["selected"][a] = grid.selected[a]
    for name in ("task_seconds", "finished_at"):
        for a in blocks.get(name, []):
            group[name][a] = np.full(group[name].shape[1:], np.nan)
    for a in blocks.get("done", []):
        if a in blocks.get("finished_at", []):
            rebuilt = np.zeros(group["done"].shape[1:], dtype=bool)
        else:
            rebuilt = np.isfinite(np.asarray(group["finished_at"][a], dtype=np.float64))
        rebuilt &= grid.selected[a]
        group["done"][a] = rebuilt
        lost += int((grid.selected[a] & ~rebuilt).sum())
    lost_cells = dmg.lost_cells()
    for a in {cell[0] for cell in lost_cells}:
        blk = np.asarray(group["done"][a], dtype=bool)
        for (a2, m, r, l) in lost_cells:
            if a2 == a and blk[m, r, l]:
                blk[m, r, l] = False
                lost += 1
        group["done"][a] = blk
    return lost


def _why(error: Exception) -> str:
    text = str(error)
    if "checksum" in text.lower():
        return "checksum mismatch"
    first = text.splitlines()[0] if text else "unreadable chunk"
    return f"{type(error).__name__}: {first[:120]}"


def raise_damaged(path, group, array: str, error: Exception) -> None:
    """Raise DamagedStoreError naming ``array`` and its first damaged cell (or chunk)."""
    where = ""
    arr = group[array] if array in group else None
    if arr is not None and array in metric_names(group):
        names = _cell_names(group)
        for a in range(arr.shape[0]):
            cells = _damaged_cells_of(arr, a)
            if cells:
                where = f" at cell {cell_text(names, (a, *cells[0]))}"
                if len(cells) > 1:
                    where += f" (and {len(cells) - 1} more cells)"
                break
    elif arr is not None and array in CELL_ARRAY_NAMES:
        names = _cell_names(group)
        bad = [a for a in range(arr.shape[0]) if not _reads(arr, a)]
        if bad:
            alg = names[0][bad[0]] if names[0] is not None else f"index {bad[0]}"
            where = f" for algorithm {alg!r}"
    raise DamagedStoreError(
        f"store: {os.fspath(path)!r}: array {array!r} is damaged{where} ({_why(error)}); `tiring status` "
        f"lists every damaged cell and rerunning the sweep recomputes them") from None
