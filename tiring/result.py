"""``Result``: per-seed metrics of one parameter set (SPEC section 7).

The metrics of every result: SPEC 3's (``SPEC_METRICS``, ``brakes`` among them) and the counters
the built-in methods declare (``tiring.registry``: CBC's ``brakes`` and ``fallbacks``, ORCA's
``lp3``), together ``METRICS``. A plug-in method's counters and a rule's window metrics come in
addition, per run (``metric_info``, ``Result.more``).
"""
from __future__ import annotations

from dataclasses import dataclass, field
import numpy as np

from . import registry

SPEC_METRICS = ("lam", "fatness", "tangentness", "collisions", "collisions_window", "brakes",
                "min_distance", "ring_radius", "speed")

SPEC_INFO = {
    "lam": ("1", "ring quality lambda = 1 - max(mean fatness, mean tangentness)"),
    "fatness": ("1", "mean fatness Phi over the window"),
    "tangentness": ("1", "mean tangentness tau over the window"),
    "collisions": ("1", "collisions (respawned pairs) over the whole run"),
    "collisions_window": ("1", "collisions inside the metric window"),
    "min_distance": ("length", "smallest distance between two agent centres seen (NaN for r = 0)"),
    "ring_radius": ("length", "mean distance of agents from the swarm centre over the window"),
    "speed": ("length/s", "mean agent speed over the window"),
}


def metric_info(algorithms=(), rules=()) -> dict:
    """{metric: (units, long_name)} in store order: SPEC 3's, the built-in methods' counters,
    the counters of the plug-in ``algorithms`` and the window metrics of ``rules``."""
    counters = registry.counters_of(algorithms)
    out = {}
    for name in SPEC_METRICS:
        out[name] = ("1", counters[name]) if name in counters else SPEC_INFO[name]
    for name, meaning in counters.items():
        out.setdefault(name, ("1", meaning))
    for name, info in registry.window_metrics_of(rules).items():
        out.setdefault(name, info)
    return out


METRIC_INFO = metric_info()
METRICS = tuple(METRIC_INFO)


@dataclass
class Result:
    """Metrics of one parameter set, indexed by seed (arrays of shape [S]).

    With ``record_every=k``: ``times [T]`` seconds, ``positions [S, T, N, 2]`` length units and
    ``velocities [S, T, N, 2]`` length/s, sampled every k steps starting with the initial state.
    """

    params: object
    seeds: np.ndarray
    lam: np.ndarray
    fatness: np.ndarray
    tangentness: np.ndarray
    collisions: np.ndarray
    collisions_window: np.ndarray
    brakes: np.ndarray
    min_distance: np.ndarray
    ring_radius: np.ndarray
    speed: np.ndarray
    lp3: np.ndarray
    fallbacks: np.ndarray
    dt: float = 0.0
    delay_steps: int = 0
    effective_delay: float = 0.0
    precision: str = ""
    arch: str = ""
    wall_seconds: float = 0.0
    times: np.ndarray | None = None
    positions: np.ndarray | None = None
    velocities: np.ndarray | None = None
    extra: dict = field(default_factory=dict)
    more: dict = field(default_factory=dict)  # plug-in counters and window metrics, [S] each

    @classmethod
    def from_metrics(cls, *, params, seeds, values: dict, **kw) -> "Result":
        """A Result from a run's dict ``values``: METRICS as fields, every other metric the
        run's method or rule declares (``metric_info``) in ``more``."""
        names = metric_info([params.algorithm], [params.rule])
        more = {m: values[m] for m in names if m not in METRICS and m in values}
        return cls(params=params, seeds=seeds, **{m: values[m] for m in METRICS}, more=more, **kw)

    def __getattr__(self, name):
        more = self.__dict__.get("more") or {}
        if name in more:
            return more[name]
        raise AttributeError(name)

    def __len__(self):
        return len(self.seeds)

    def metric_names(self) -> list:
        return list(METRICS) + [m for m in self.more if m not in METRICS]

    def means(self) -> dict:
        return {m: float(np.mean(getattr(self, m))) for m in self.metric_names()}

    def to_dict(self, include_records: bool = False) -> dict:
        """Plain lists and numbers, JSON-ready."""
        def clean(a):
            return [None if (isinstance(x, float) and not np.isfinite(x)) else x for x in a.tolist()]

        out = {
            "params": self.params.to_dict(),
            "seeds": self.seeds.tolist(),
            "dt": self.dt,
            "delay_steps": self.delay_steps,
            "effective_delay": self.effective_delay,
            "precision": self.precision,
            "arch": self.arch,
            "wall_seconds": self.wall_seconds,
        }
        for m in self.metric_names():
            out[m] = clean(np.asarray(getattr(self, m)))
        out["mean"] = {k: (v if np.isfinite(v) else None) for k, v in self.means().items()}
        if include_records and self.times is not None:
            out["times"] = self.times.tolist()
            out["positions"] = self.positions.tolist()
            out["velocities"] = self.velocities.tolist()
        return out
