"""Animations of one swarm and the Figure 1 / Figure 2 snapshots.

``animate(params, seed, out, frames=..., fps=..., every=...)`` runs one seed with recording on and
writes a GIF (Pillow) and, when matplotlib finds an ffmpeg writer, an MP4 beside it. Agents are discs
of their true radius (small markers for r = 0) with velocity arrows and short trails; collisions are
marked where they happened and respawned agents are drawn orange for a while; the time, the
instantaneous fatness Phi and tangentness tau, and the running lambda are shown, all computed here in
numpy from the recorded states (``tiring.reference.ring_metrics``, ``running_lambda``). Respawns are detected from the
recording alone (``detect_respawns``): a displacement no agent can make under the acceleration bound,
landing at rest (velocity exactly 0 when every step is recorded).

``snapshots(out_dir)`` renders the six situations of the paper's Figure 1 from the parameter sets in
``SITUATIONS`` (documented in docs/SNAPSHOTS.md) and a Figure 2-like strip of rings with their lambda.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math
from pathlib import Path
import sys

import numpy as np

from .errors import ConfigError
from .params import Params
from .reference import ring_metrics
from . import registry

AGENT = "#1f77b4"
RESPAWNED = "#ff7f0e"
COLLISION = "#d62728"


# ----------------------------------------------------------------------------------------------
# per-frame metrics from recorded states (SPEC section 3)

def running_lambda(times, phi, tau, window: float) -> np.ndarray:
    """lambda = 1 - max(mean Phi, mean tau) over the records in (t - window, t] (from t = 0 early on)."""
    times = np.asarray(times, dtype=float)
    c_phi = np.concatenate([[0.0], np.cumsum(phi)])
    c_tau = np.concatenate([[0.0], np.cumsum(tau)])
    hi = np.arange(1, len(times) + 1)
    lo = np.searchsorted(times, times - window, side="right") if window > 0 else hi - 1
    lo = np.minimum(lo, hi - 1)
    n = hi - lo
    return 1.0 - np.maximum((c_phi[hi] - c_phi[lo]) / n, (c_tau[hi] - c_tau[lo]) / n)


def detect_respawns(times, positions, velocities, *, a_max: float, dt: float) -> np.ndarray:
    """[T, N] bool: agent i respawned between records k-1 and k (never at k = 0).

    A respawn moves an agent to the lower-left of the swarm at rest. Between two records Delta t
    apart an agent can move at most |v| Delta t + a_max Delta t (Delta t + dt) / 2 (semi-implicit
    Euler with |u| <= a_max), and after a respawn its speed is at most a_max Delta t. A record is a
    respawn when the displacement exceeds that bound (with 5 % slack) and the speed is consistent
    with a restart from rest; when every step is recorded the velocity must be exactly 0.
    """
    t = np.asarray(times, dtype=float)
    p = np.asarray(positions, dtype=float)
    v = np.asarray(velocities, dtype=float)
    out = np.zeros(p.shape[:2], dtype=bool)
    if len(t) < 2:
        return out
    gap = np.diff(t)[:, None]  # [T-1, 1]
    step = np.linalg.norm(p[1:] - p[:-1], axis=-1)
    speed_prev = np.linalg.norm(v[:-1], axis=-1)
    speed = np.linalg.norm(v[1:], axis=-1)
    bound = speed_prev * gap + 0.5 * a_max * gap * (gap + dt)
    jump = step > 1.05 * bound + 1e-12
    every_step = np.all(np.abs(gap - dt) <= 1e-9 * max(dt, 1.0))
    if every_step:
        rest = speed == 0.0
    else:
        rest = speed <= 1.05 * a_max * gap + 1e-12
    out[1:] = jump & rest
    return out


# ----------------------------------------------------------------------------------------------
# recording plan

def _divisors(n: int) -> list[int]:
    small = [d for d in range(1, int(math.isqrt(n)) + 1) if n % d == 0]
    return sorted(set(small + [n // d for d in small]))


def _plan(params: Params, frames: int, every: int | None, trail: float):
    """(record_every, records_per_frame, n_frames, steps_to_run).

    Records come about 12 per trail length (fine enough for trails and for telling respawns from
    motion), never more than ~1e6 agent-records in all. Without ``every`` the frames spread over the
    whole run, ``every`` rounded to a multiple of the record interval; with ``every`` the record
    interval is a divisor of it, and a movie shorter than the run simulates only what it shows.
    """
    if isinstance(frames, bool) or not isinstance(frames, (int, np.integer)) or frames < 1:
        raise ConfigError(f"frames: expected an integer >= 1, got {frames!r}")
    if every is not None and (isinstance(every, bool) or not isinstance(every, (int, np.integer)) or every < 1):
        raise ConfigError(f"every: expected an integer >= 1 (steps between frames), got {every!r}")
    n_steps = params.n_steps
    dt = params.time_step
    cap = max(2000, 1_000_000 // params.n_agents)
    want = max(1, int(round(trail / 12.0 / dt))) if trail > 0 else n_steps
    spread = every is None
    if spread:
        every = max(1, n_steps // max(frames - 1, 1))
        rec = min(max(want, math.ceil(n_steps / cap)), every)
        every = (every // rec) * rec
    every = int(every)
    n_frames = int(min(frames, n_steps // every + 1))
    steps = (n_frames - 1) * every if n_frames > 1 else min(n_steps, every)
    if spread or steps >= n_steps - every:
        steps = n_steps  # (nearly) the whole run; otherwise a short movie runs only what it shows
    min_rec = math.ceil(steps / cap)
    divs = [d for d in _divisors(every) if d >= min_rec] or [every]
    fine = [d for d in divs if d <= max(want, min_rec)]
    rec = max(fine) if fine else min(divs)
    return rec, every // rec, n_frames, steps


def _shorten(params: Params, steps: int) -> Params:
    if steps >= params.n_steps:
        return params
    t_end = steps * params.time_step
    return params.replace(t_end=t_end, window=min(params.window, t_end))


def record(params: Params, seed: int, *, frames: int = 200, every: int | None = None,
           trail: float = 10.0, arch=None, precision=None):
    """Run one seed with recording; returns a ``Recording``."""
    from . import simulate

    rec, sub, n_frames, steps = _plan(params, frames, every, trail)
    p = _shorten(params, steps)
    res = simulate(p, [int(seed)], record_every=rec, arch=arch, precision=precision)
    return Recording.from_result(res, sub=sub, n_frames=n_frames)


@dataclass
class Recording:
    """Recorded states of one swarm: ``times [T]``, ``positions/velocities [T, N, 2]``; frame k shows
    record ``k * sub``."""

    params: Params
    seed: int
    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    sub: int
    n_frames: int
    lam_result: float = float("nan")
    collisions_result: int = 0
    phi: np.ndarray = field(init=False)
    tau: np.ndarray = field(init=False)
    lam: np.ndarray = field(init=False)
    respawn: np.ndarray = field(init=False)

    def __post_init__(self):
        self.phi, self.tau = ring_metrics(self.positions, self.velocities)
        self.lam = running_lambda(self.times, self.phi, self.tau, self.params.window)
        if self.params.collisions and self.params.radius > 0:
            self.respawn = detect_respawns(self.times, self.positions, self.velocities,
                                           a_max=self.params.a_max, dt=self.params.time_step)
        else:
            self.respawn = np.zeros(self.positions.shape[:2], dtype=bool)

    @classmethod
    def from_result(cls, res, *, sub=1, n_frames=None, index=0):
        T = res.positions.shape[1]
        if n_frames is None:
            n_frames = (T - 1) // sub + 1
        return cls(params=res.params, seed=int(res.seeds[index]), times=res.times,
                   positions=res.positions[index], velocities=res.velocities[index], sub=sub,
                   n_frames=min(n_frames, (T - 1) // sub + 1), lam_result=float(res.lam[index]),
                   collisions_result=int(res.collisions[index]))

    def frame_record(self, k: int) -> int:
        return min(k * self.sub, len(self.times) - 1)

    @property
    def collision_count(self) -> np.ndarray:
        """Detected collisions up to each record (respawned agents / 2)."""
        return np.cumsum(self.respawn.sum(axis=1)) // 2


# ----------------------------------------------------------------------------------------------
# drawing

def _robust_view(rec: Recording, records) -> tuple[np.ndarray, float]:
    """Per-record view centres (median position, smoothed) and one half-width for all of them."""
    p = rec.positions[records]
    centre = np.median(p, axis=1)
    if len(records) > 4:
        k = max(1, len(records) // 40)
        pad = np.pad(centre, ((k, k), (0, 0)), mode="edge")
        kern = np.ones(2 * k + 1) / (2 * k + 1)
        centre = np.stack([np.convolve(pad[:, i], kern, mode="valid") for i in range(2)], axis=1)
    d = np.linalg.norm(p - centre[:, None], axis=-1)
    spread = np.percentile(np.percentile(d, 90, axis=1), 95)
    half = max(1.15 * spread + 4 * rec.params.radius, 1.0)
    return centre, half


class _Scene:
    """The artists of one swarm panel, updated per record."""

    def __init__(self, ax, rec: Recording, *, centre, half, trail=10.0, marks=None, arrow=None,
                 title=True, info=True):
        from matplotlib.collections import EllipseCollection, LineCollection

        self.ax, self.rec, self.trail = ax, rec, trail
        self.centre, self.half = centre, half
        p = rec.params
        self.marks = marks if marks is not None else max(20.0, 4 * trail)  # seconds a mark stays
        self.arrow = arrow if arrow is not None else 0.12 * half / p.v0  # seconds of motion per arrow
        ax.set_aspect("equal")
        ax.tick_params(labelsize=7)
        self.trails = LineCollection([], colors="0.55", linewidths=0.8, alpha=0.8, zorder=1)
        ax.add_collection(self.trails)
        pos0 = rec.positions[0]
        if p.radius > 0:
            self.discs = EllipseCollection(np.full(p.n_agents, 2 * p.radius), np.full(p.n_agents, 2 * p.radius),
                                           np.zeros(p.n_agents), units="xy", offsets=pos0,
                                           offset_transform=ax.transData, facecolors=AGENT,
                                           edgecolors="k", linewidths=0.3, zorder=3)
            ax.add_collection(self.discs)
            self.dots = None
        else:
            self.discs = None
            self.dots = ax.scatter(pos0[:, 0], pos0[:, 1], s=9, c=AGENT, zorder=3, linewidths=0)
        self.quiver = ax.quiver(pos0[:, 0], pos0[:, 1], np.zeros(p.n_agents), np.zeros(p.n_agents),
                                angles="xy", scale_units="xy", scale=1.0, color="k", width=0.003,
                                headwidth=4, headlength=5, zorder=4)
        self.hits = ax.scatter([], [], marker="x", s=40, c=COLLISION, linewidths=1.5, zorder=5,
                               label="collision")
        self.spawns = ax.scatter([], [], marker="o", s=60, facecolors="none", edgecolors=RESPAWNED,
                                 linewidths=1.2, zorder=5, label="respawn")
        self.info = ax.text(0.01, 0.99, "", transform=ax.transAxes, va="top", ha="left", fontsize=8,
                            family="monospace", zorder=6,
                            bbox=dict(boxstyle="round", fc="white", ec="0.7", alpha=0.85)) if info else None
        if title:
            ax.set_title(describe(p, rec.seed), fontsize=8)
        # respawn events: (record, agent, old position, new position)
        ks, ii = np.nonzero(rec.respawn)
        self.ev_k, self.ev_i = ks, ii
        self.ev_old = rec.positions[ks - 1, ii] if len(ks) else np.zeros((0, 2))
        self.ev_new = rec.positions[ks, ii] if len(ks) else np.zeros((0, 2))
        self.ev_t = rec.times[ks] if len(ks) else np.zeros(0)

    def recent_count(self, k: int) -> int:
        """Collisions marked at record k (respawned agents in the mark window / 2)."""
        t = self.rec.times[k]
        return int(((self.ev_k <= k) & (self.ev_t > t - self.marks)).sum() // 2)

    def update(self, k: int, centre_index: int | None = None):
        rec, p = self.rec, self.rec.params
        t = rec.times[k]
        pos, vel = rec.positions[k], rec.velocities[k]
        c = self.centre[centre_index if centre_index is not None else 0]
        self.ax.set_xlim(c[0] - self.half, c[0] + self.half)
        self.ax.set_ylim(c[1] - self.half, c[1] + self.half)
        # trails over (t - trail, t], broken at respawns
        lo = int(np.searchsorted(rec.times, t - self.trail, side="left"))
        seg = rec.positions[lo:k + 1]  # [m, N, 2]
        if len(seg) >= 2:
            pieces = np.stack([seg[:-1], seg[1:]], axis=2)  # [m-1, N, 2, 2]
            keep = ~rec.respawn[lo + 1:k + 1]
            self.trails.set_segments(list(pieces[keep]))
        else:
            self.trails.set_segments([])
        recent = (self.ev_k <= k) & (self.ev_t > t - self.marks)
        hot = np.zeros(p.n_agents, dtype=bool)
        hot[self.ev_i[recent]] = True
        colours = np.where(hot[:, None], np.array([[1.0, 0.5, 0.05, 1.0]]), np.array([[0.12, 0.47, 0.71, 1.0]]))
        if self.discs is not None:
            self.discs.set_offsets(pos)
            self.discs.set_facecolors(colours)
        else:
            self.dots.set_offsets(pos)
            self.dots.set_facecolors(colours)
        self.quiver.set_offsets(pos)
        self.quiver.set_UVC(vel[:, 0] * self.arrow, vel[:, 1] * self.arrow)
        self.hits.set_offsets(self.ev_old[recent] if recent.any() else np.zeros((0, 2)))
        self.spawns.set_offsets(self.ev_new[recent] if recent.any() else np.zeros((0, 2)))
        if self.info is not None:
            coll = int(rec.collision_count[k])
            self.info.set_text(f"t = {t:8.1f} s\n"
                               f"\u03bb = {rec.lam[k]:.3f} (last {min(t, p.window):.0f} s)\n"
                               f"\u03a6 = {rec.phi[k]:.3f}  \u03c4 = {rec.tau[k]:.3f}\n"
                               f"collisions = {coll}")


def describe(p: Params, seed=None) -> str:
    parts = [p.algorithm, f"N={p.n_agents}", f"r={p.radius:g}", f"l_r={p.sensing:g}"]
    if p.algorithm != "none":
        parts.append(f"c_r={p.cautiousness:g}")
    if not p.collisions:
        parts.append("no collisions")
    if seed is not None:
        parts.append(f"seed {seed}")
    return "  ".join(parts)


def _writers(out: Path, mp4: bool):
    """(gif path, mp4 path or None)."""
    from matplotlib import animation

    suffix = out.suffix.lower()
    if suffix not in ("", ".gif", ".mp4"):
        raise ConfigError(f"out: {out} must end in .gif or .mp4")
    gif = out.with_suffix(".gif")
    have_ffmpeg = animation.writers.is_available("ffmpeg")
    if suffix == ".mp4" and not have_ffmpeg:
        print(f"tiring: no ffmpeg writer found; writing {gif} only", file=sys.stderr)
    return gif, (out.with_suffix(".mp4") if (mp4 or suffix == ".mp4") and have_ffmpeg else None)


def animate(params: Params, seed: int, out, *, frames: int = 200, fps: int = 20, every: int | None = None,
            trail: float = 10.0, dpi: int = 80, mp4: bool = True, arch=None, precision=None) -> list[str]:
    """Simulate ``params`` for one seed and write an animation; returns the paths written.

    frames: frames in the movie (fewer if the run has fewer steps); every: simulation steps between
    frames (default: spread the frames over the whole run; with a small ``every`` only the first
    (frames - 1) * every steps are simulated); fps: frames per second; trail: trail length, simulated
    seconds. ``out`` ending in .gif or .mp4: a GIF is always written and an MP4 beside it when an
    ffmpeg writer is available (``mp4=False`` turns that off).
    """
    if not isinstance(params, Params):
        raise ConfigError(f"params: expected tiring.Params, got {type(params).__name__}")
    if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not (0 < fps <= 100):
        raise ConfigError(f"fps: expected a number in (0, 100], got {fps!r}")
    out = Path(out)
    if out.suffix == "":
        out = out.with_suffix(".gif")
    gif, mp4_path = _writers(out, mp4)
    rec = record(params, seed, frames=frames, every=every, trail=trail, arch=arch, precision=precision)
    return write_animation(rec, gif, mp4_path, fps=fps, trail=trail, dpi=dpi)


def write_animation(rec: Recording, gif: Path, mp4_path: Path | None = None, *, fps=20, trail=10.0,
                    dpi=80) -> list[str]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from PIL import Image

    records = np.array([rec.frame_record(k) for k in range(rec.n_frames)])
    centre, half = _robust_view(rec, records)
    fig = Figure(figsize=(6.0, 7.2), dpi=dpi)
    canvas = FigureCanvasAgg(fig)
    gs = fig.add_gridspec(2, 1, height_ratios=[5, 1], left=0.1, right=0.97, top=0.95, bottom=0.06,
                          hspace=0.18)
    ax = fig.add_subplot(gs[0])
    scene = _Scene(ax, rec, centre=centre, half=half, trail=trail)
    ax.legend(loc="upper right", fontsize=7, framealpha=0.8, handletextpad=0.2)
    ax.set_xticks([])  # the view follows the swarm: a scale bar instead of ticks (and faster frames)
    ax.set_yticks([])
    ax.set_xlabel("view follows the swarm centre; bar: length units", fontsize=7, labelpad=2)
    _scale_bar(ax, half)
    ax2 = fig.add_subplot(gs[1])
    ax2.set_xlim(0, max(rec.times[records[-1]], 1e-9))
    ax2.set_ylim(0, 1)
    ax2.set_xlabel("t [s]", fontsize=7, labelpad=1)
    ax2.set_ylabel(r"running $\lambda$", fontsize=7)
    ax2.tick_params(labelsize=7)
    ax2.grid(alpha=0.3)
    line, = ax2.plot([], [], color="C0", lw=1)
    dot, = ax2.plot([], [], "o", color="C0", ms=3)
    images = []
    writer = None
    gif.parent.mkdir(parents=True, exist_ok=True)
    if mp4_path is not None:
        from matplotlib import animation

        writer = animation.FFMpegWriter(fps=fps)
        writer.setup(fig, str(mp4_path), dpi=dpi)
    try:
        for f, k in enumerate(records):
            scene.update(int(k), f)
            line.set_data(rec.times[:k + 1], rec.lam[:k + 1])
            dot.set_data([rec.times[k]], [rec.lam[k]])
            canvas.draw()
            rgba = np.asarray(canvas.buffer_rgba())
            images.append(Image.fromarray(rgba[..., :3].copy()).quantize(colors=128, method=Image.Quantize.MEDIANCUT))
            if writer is not None:
                writer.grab_frame()
    finally:
        if writer is not None:
            writer.finish()
    duration = max(1, int(round(1000.0 / fps)))
    images[0].save(gif, save_all=True, append_images=images[1:], duration=duration, loop=0,
                   optimize=False, disposal=1)
    paths = [str(gif)]
    if mp4_path is not None:
        paths.append(str(mp4_path))
    return paths


# ----------------------------------------------------------------------------------------------
# Figure 1 and Figure 2 snapshots (parameter sets documented in docs/SNAPSHOTS.md)

@dataclass(frozen=True)
class Situation:
    key: str
    caption: str
    params: dict
    seed: int = 0
    trail: float = 15.0
    marks: float = 60.0  # collisions in the last ``marks`` seconds are marked


SITUATIONS: tuple[Situation, ...] = (
    Situation("a_perfect_ring", "(a) Perfect ring with collisions disabled",
              dict(algorithm="none", radius=0.05, sensing=1.0, collisions=False, t_end=3000.0,
                   window=500.0)),
    Situation("b_collisions", "(b) Collisions from insufficient collision avoidance",
              dict(algorithm="potential", radius=0.05, sensing=0.3, cautiousness=0.01,
                   t_end=2000.0, window=500.0), marks=100.0),
    Situation("c_scattering", "(c) Excessive collision avoidance",
              dict(algorithm="gyro", radius=0.05, sensing=1.0, cautiousness=1.0,
                   t_end=2000.0, window=500.0)),
    Situation("d_cbc_deadlock", "(d) A deadlock with CBC",
              dict(algorithm="cbc", radius=0.25, sensing=1.0, cautiousness=1000.0, t_end=1500.0,
                   window=500.0)),
    Situation("e_orca_flock", "(e) ORCA causing an \"unplanned flock\"",
              dict(algorithm="orca", radius=0.15, sensing=0.8, cautiousness=0.3, t_end=2000.0,
                   window=500.0), seed=3),
    Situation("f_orca_double_mill", "(f) Attempted double-milling with ORCA",
              dict(algorithm="orca", radius=0.1, sensing=1.0, cautiousness=10.0, t_end=1500.0,
                   window=500.0)),
)

# Figure 2: rings of decreasing quality, one ORCA batch (shared t_end and dt): (r, l_r, c_r, seed)
STRIP = dict(algorithm="orca", t_end=1500.0, window=500.0)
STRIP_CASES = ((0.0, 0.5, 0.1, 1), (0.1, 0.5, 0.1, 0), (0.15, 0.5, 0.1, 0), (0.15, 0.5, 1.0, 0),
               (0.1, 0.5, 10.0, 0), (0.15, 0.8, 0.3, 3))
STRIP_TRAIL = 15.0


def read_situations(path) -> tuple[Situation, ...]:
    """Situations from a TOML file, for ``tiring snapshots --situations`` (any method or rule,
    plug-ins included)::

        [[situation]]
        key = "social_ring"                 # the PNG's name (letters, digits, _ and -)
        caption = "Social force, l_r = 1"   # optional (default: the key)
        seed = 0                            # optional (default 0)
        trail = 15.0                        # optional, simulated seconds (default 15)
        [situation.params]                  # tiring.Params fields
        algorithm = "social"
        radius = 0.1

    Every entry is checked here (ConfigError naming it): nothing is simulated before all are valid."""
    import re
    import tomllib

    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except FileNotFoundError:
        raise ConfigError(f"situations: {path} not found") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as e:
        raise ConfigError(f"situations: {path} cannot be read as TOML ({e})") from None
    unknown = set(data) - {"situation"}
    items = data.get("situation")
    if unknown or not isinstance(items, list) or not items:
        raise ConfigError(f"situations: {path} needs one or more [[situation]] tables and nothing else")
    out = []
    for n, item in enumerate(items):
        where = f"situations: situation {n + 1}"
        extra = set(item) - {"key", "caption", "seed", "trail", "params"}
        if extra:
            raise ConfigError(f"{where}: unknown key {sorted(extra)[0]!r}")
        key = item.get("key")
        if not isinstance(key, str) or not re.fullmatch(r"[A-Za-z0-9_-]{1,64}", key):
            raise ConfigError(f"{where}: key must be a name of letters, digits, _ and -, got {key!r}")
        seed, trail = item.get("seed", 0), item.get("trail", 15.0)
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ConfigError(f"{where}: seed must be an integer >= 0, got {seed!r}")
        if isinstance(trail, bool) or not isinstance(trail, (int, float)) or not trail > 0:
            raise ConfigError(f"{where}: trail must be seconds > 0, got {trail!r}")
        params = item.get("params", {})
        if not isinstance(params, dict):
            raise ConfigError(f"{where}: params must be a table of tiring.Params fields")
        try:
            Params(**params)
        except TypeError as e:
            raise ConfigError(f"{where}: params: {e}") from None
        out.append(Situation(key, str(item.get("caption", key)), dict(params), seed=seed,
                             trail=float(trail)))
    return tuple(out)


def snapshot_figure(rec: Recording, ax, *, trail=15.0, marks=60.0, caption=None):
    """Draw the last record of ``rec`` into ``ax`` (trails, respawn marks, lambda)."""
    k = len(rec.times) - 1
    centre, half = _robust_view(rec, np.arange(max(0, k - 200), k + 1))
    scene = _Scene(ax, rec, centre=centre[-1:], half=half, trail=trail, marks=marks, title=False,
                   info=False)
    scene.update(k, 0)
    lines = [caption] if caption else []
    lines.append(describe(rec.params, rec.seed))
    ax.set_title("\n".join(lines), fontsize=7)
    ax.text(0.02, 0.02, f"t = {rec.times[k]:.0f} s   $\\lambda$ = {rec.lam_result:.2f}\n"
            f"collisions = {rec.collisions_result} ({int(scene.recent_count(k))} in last {marks:g} s)",
            transform=ax.transAxes, fontsize=7,
            va="bottom", bbox=dict(boxstyle="round", fc="white", ec="0.7", alpha=0.85))
    ax.set_xticks([])
    ax.set_yticks([])
    _scale_bar(ax, half)


def _scale_bar(ax, half):
    """A bar of a round length (1, 2, 5 x 10^k length units) in the lower right corner."""
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    target = 0.4 * half
    k = math.floor(math.log10(target))
    length = max(m * 10.0 ** k for m in (1, 2, 5) if m * 10.0 ** k <= target)
    ax.add_artist(AnchoredSizeBar(ax.transData, length, f"{length:g}", "lower right", pad=0.3,
                                  sep=2, frameon=False, size_vertical=0, fontproperties={"size": 7}))


def _snapshot_record(params: Params, seed: int, trail: float, arch=None) -> Recording:
    """Record only as finely as the trail needs (about 12 points per trail)."""
    from . import simulate

    rec_every = max(1, int(round(trail / 12.0 / params.time_step)))
    res = simulate(params, [seed], record_every=rec_every, arch=arch)
    return Recording.from_result(res)


def snapshots(out_dir, *, only=None, arch=None, strip=True, situations=None) -> list[str]:
    """Render the Figure 1 situations (one PNG each plus ``figure1.png``) and ``figure2.png``.

    only: iterable of situation keys (default all). ``situations``: your own (``read_situations``)
    instead of the paper's; then no ``figure2.png``. Returns the paths written.
    """
    from matplotlib.figure import Figure

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written, panels = [], []
    if situations is not None:
        strip = False
    for sit in SITUATIONS if situations is None else situations:
        if only is not None and sit.key not in only:
            continue
        p = Params(**sit.params)
        rec = _snapshot_record(p, sit.seed, sit.trail, arch=arch)
        fig = Figure(figsize=(4.2, 4.4), dpi=110, layout="constrained")
        snapshot_figure(rec, fig.add_subplot(), trail=sit.trail, marks=sit.marks,
                        caption=sit.caption)
        path = out / f"{sit.key}.png"
        fig.savefig(path)
        written.append(str(path))
        panels.append((sit, rec))
        print(f"tiring: {sit.key}: lambda = {rec.lam_result:.3f}, collisions = {rec.collisions_result}",
              file=sys.stderr)
    if panels:
        fig = Figure(figsize=(2.9 * len(panels), 3.3), dpi=110, layout="constrained")
        axes = fig.subplots(1, len(panels), squeeze=False)[0]
        for ax, (sit, rec) in zip(axes, panels):
            snapshot_figure(rec, ax, trail=sit.trail, marks=sit.marks, caption=sit.caption)
        path = out / "figure1.png"
        fig.savefig(path)
        written.append(str(path))
    if strip and (only is None or "strip" in only):
        written.append(lambda_strip(out / "figure2.png", arch=arch))
    return written


def lambda_strip(path, *, arch=None) -> str:
    """A Figure 2-like strip: final states of one batch (``STRIP`` with ``STRIP_CASES``), by lambda.

    Returns the path written.
    """
    from matplotlib.figure import Figure
    from .engine import run_batch
    from .result import Result, METRICS

    base = Params(**STRIP)
    strip_params = [base.replace(radius=r, sensing=l, cautiousness=c) for r, l, c, _ in STRIP_CASES]
    seeds = [s for *_, s in STRIP_CASES]
    trail = STRIP_TRAIL
    rec_every = max(1, int(round(trail / 12.0 / min(p.time_step for p in strip_params))))
    out = run_batch(strip_params, seeds, record_every=rec_every, arch=arch)
    recs = []
    for s, p in enumerate(strip_params):
        res = Result(params=p, seeds=np.array([seeds[s]]), **{m: out[m][s:s + 1] for m in METRICS})
        res.times, res.positions, res.velocities = out["times"], out["positions"][s:s + 1], out["velocities"][s:s + 1]
        recs.append(Recording.from_result(res))
    recs.sort(key=lambda r: -r.lam_result)
    fig = Figure(figsize=(2.6 * len(recs), 3.0), dpi=110, layout="constrained")
    axes = fig.subplots(1, len(recs), squeeze=False)[0]
    for ax, rec in zip(axes, recs):
        snapshot_figure(rec, ax, trail=trail, caption=f"$\\lambda$ = {rec.lam_result:.2f}")
    fig.suptitle(rf"Examples of the ring quality $\lambda$ ({registry.get(base.algorithm).label}, "
                 rf"t = {base.t_end:g} s, $\lambda$ over the last {base.window:g} s)", fontsize=9)
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    return str(path)
