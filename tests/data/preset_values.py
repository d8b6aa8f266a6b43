"""Regenerate tests/data/preset_values.json: every preset's axis values as exact decimal strings.

    python tests/data/preset_values.py        # from the repository root

The values are computed here without tiring's axis code, by the rules docs/GRID.md ("Values")
states: a linspace is start + i * step in IEEE double (step = (stop - start) / (num - 1), the
last value exactly stop), which is correctly rounded on every CPU; a logspace is
10 ** linspace(log10(start), log10(stop), num) with log10 and every power computed with Python's
decimal module at 50 digits and rounded once to the nearest double (the ends exactly start and
stop). tests/test_grid_values.py compares every preset with this file bit for bit, so a change
of the method (or a CPU-dependent value) shows up as a failing test, not as a new fingerprint.
"""
from __future__ import annotations

import json
import os
import sys
import tomllib
from decimal import Decimal, localcontext

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
PRESETS = os.path.join(ROOT, "tiring", "presets")
OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "preset_values.json")
# each method's c_r range and scale (SPEC section 4; tiring/registry.py must agree)
CAUTIOUSNESS = {"potential": (0.0, 1.0, "linear"), "gyro": (0.0, 1.0, "linear"),
                "cbc": (1e-5, 1e5, "log"), "orca": (0.1, 10.0, "log")}


def linspace(start: float, stop: float, num: int) -> list[float]:
    if num == 1:
        return [float(start)]
    step = (stop - start) / (num - 1)
    values = [i * step + start for i in range(num)]
    values[-1] = float(stop)
    return values


def logspace(start: float, stop: float, num: int) -> list[float]:
    with localcontext() as ctx:
        ctx.prec = 50
        exponents = linspace(float(Decimal(start).log10()), float(Decimal(stop).log10()), num)
        values = [float(Decimal(10) ** Decimal(e)) for e in exponents]
    values[0], values[-1] = float(start), float(stop)
    return values


def axis(spec) -> list[float]:
    if isinstance(spec, list):
        return [float(v) for v in spec]
    (kind, (start, stop, num)), = spec.items()
    return linspace(float(start), float(stop), num) if kind == "linspace" else \
        logspace(float(start), float(stop), num)


def int_axis(spec) -> list[int]:
    return list(spec) if isinstance(spec, list) else list(range(*spec["range"]))


def preset(path: str) -> dict:
    with open(path, "rb") as f:
        spec = tomllib.load(f)
    caut = spec.get("cautiousness", {})
    count = caut.get("count")
    values = {"radius": axis(spec["radius"]), "sensing": axis(spec["sensing"]), "cautiousness": {}}
    for alg in spec["algorithms"]:
        if alg == "none":
            continue
        if alg in caut:
            values["cautiousness"][alg] = axis(caut[alg])
        else:
            lo, hi, scale = CAUTIOUSNESS[alg]
            values["cautiousness"][alg] = (logspace if scale == "log" else linspace)(lo, hi, count)
    return {"algorithms": spec["algorithms"], "n_agents": int_axis(spec.get("n_agents", [20])),
            "seeds": int_axis(spec["seeds"]),
            "radius": [repr(v) for v in values["radius"]],
            "sensing": [repr(v) for v in values["sensing"]],
            "cautiousness": {a: [repr(v) for v in vs] for a, vs in values["cautiousness"].items()}}


def main() -> int:
    names = sorted(n[:-5] for n in os.listdir(PRESETS) if n.endswith(".toml"))
    doc = {name: preset(os.path.join(PRESETS, f"{name}.toml")) for name in names}
    with open(OUT, "w", encoding="utf-8") as f:
        json.dump(doc, f, indent=1)
        f.write("\n")
    print(f"{OUT}: {len(doc)} presets", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
