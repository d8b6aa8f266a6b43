"""``Result``: per-seed metrics of one parameter set (SPEC section 7)."""
from __future__ import annotations

from dataclasses import dataclass, field
import numpy as np

METRICS = ("lam", "fatness", "tangentness", "collisions", "collisions_window", "brakes",
           "min_distance", "ring_radius", "speed", "lp3", "fallbacks")

METRIC_INFO = {
    "lam": ("1", "ring quality lambda = 1 - max(mean fatness, mean tangentness)"),
    "fatness": ("1", "mean fatness Phi over the window"),
    "tangentness": ("1", "mean tangentness tau over the window"),
    "collisions": ("1", "collisions (respawned pairs) over the whole run"),
    "collisions_window": ("1", "collisions inside the metric window"),
    "brakes": ("1", "CBC brakes (infeasible QPs), agent-steps"),
    "min_distance": ("length", "smallest distance between two agent centres seen (NaN for r = 0)"),
    "ring_radius": ("length", "mean distance of agents from the swarm centre over the window"),
    "speed": ("length/s", "mean agent speed over the window"),
    "lp3": ("1", "ORCA agent-steps that needed linear program 3"),
    "fallbacks": ("1", "CBC agent-steps finished by the OSQP fallback"),
}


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

    def __len__(self):
        return len(self.seeds)

    def means(self) -> dict:
        return {m: float(np.mean(getattr(self, m))) for m in METRICS}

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
        for m in METRICS:
            out[m] = clean(getattr(self, m))
        out["mean"] = {k: (v if np.isfinite(v) else None) for k, v in self.means().items()}
        if include_records and self.times is not None:
            out["times"] = self.times.tolist()
            out["positions"] = self.positions.tolist()
            out["velocities"] = self.velocities.tolist()
        return out
