"""Summary plots of a run (matplotlib, Agg backend, imported lazily): phase timeline, time to stand, success by height.

Each function writes one PNG (atomically: temp file + ``os.replace``) and returns its path.
"""

from __future__ import annotations

import os
import uuid
from pathlib import Path

import numpy as np

from .model import RisePhase
from .preview import UNKNOWN_COLOR, legend_entries, phase_color
from .report import time_to_stand

__all__ = ["plot_phase_timeline", "plot_success_by_height", "plot_time_to_stand"]


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: str | os.PathLike) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.{uuid.uuid4().hex[:8]}.tmp{path.suffix}")
    fig.savefig(tmp, dpi=120, bbox_inches="tight")
    _pyplot().close(fig)
    os.replace(tmp, path)
    return path


def _valid(values) -> np.ndarray:
    v = np.asarray(values, dtype=np.float64)
    return np.where(np.isfinite(v) & (v >= 0.0), v, np.nan)


def plot_phase_timeline(path: str | os.PathLike, phase_history: np.ndarray, times: np.ndarray) -> Path:
    """Image of each character's rise phase over time (rows: characters, columns: frames).

    Args:
        path: Output PNG.
        phase_history: :class:`~crowdrise.model.RisePhase` per frame and character, shape (frames, N).
        times: Time of each frame [s], shape (frames,).
    """
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.patches import Patch

    plt = _pyplot()
    ph = np.asarray(phase_history)
    t = np.asarray(times, dtype=np.float64)
    n = ph.shape[1] if ph.ndim == 2 else 0
    fig, ax = plt.subplots(figsize=(10, max(2.5, min(12.0, 0.25 * n + 1.5))))
    top = max(int(p) for p in RisePhase) + 1  # values past the enum (none expected) draw in UNKNOWN_COLOR
    cmap = ListedColormap([phase_color(v) for v in range(top)] + [UNKNOWN_COLOR])
    norm = BoundaryNorm(np.arange(top + 2) - 0.5, top + 1)
    t0, t1 = (float(t[0]), float(t[-1])) if len(t) else (0.0, 1.0)
    ax.imshow(
        np.clip(ph, 0, top).T,
        aspect="auto",
        interpolation="nearest",
        cmap=cmap,
        norm=norm,
        extent=(t0, t1 if t1 > t0 else t0 + 1.0, n - 0.5, -0.5),
    )
    ax.set_xlabel("time [s]")
    ax.set_ylabel("character")
    present = [(label, color) for label, color, values in legend_entries() if np.isin(ph, values).any()]
    ax.legend(
        handles=[Patch(color=color, label=label) for label, color in present],
        loc="upper left",
        bbox_to_anchor=(1.01, 1.0),
        frameon=False,
    )
    ax.set_title("Rise phase per character")
    return _save(fig, path)


def plot_time_to_stand(path: str | os.PathLike, metrics: dict, *, bins: int = 20) -> Path:
    """Histogram of the time to stand (from coming to rest, :func:`crowdrise.report.time_to_stand`) [s].

    Args:
        path: Output PNG.
        metrics: Per-character metrics with ``time_fallen``, ``time_stood`` and optionally ``time_rested``
            (-1 = not reached).
        bins: Histogram bins.
    """
    plt = _pyplot()
    dt = time_to_stand(metrics)
    ok = np.isfinite(dt)
    fig, ax = plt.subplots(figsize=(6, 4))
    if ok.any():
        ax.hist(dt[ok], bins=bins, color=phase_color(RisePhase.STANDING), edgecolor="white")
    n_fallen = int(np.isfinite(_valid(metrics["time_fallen"])).sum())
    ax.set_title(f"Time to stand: {int(ok.sum())} of {n_fallen} fallen characters stood back up")
    ax.set_xlabel("time from coming to rest to standing [s]")
    ax.set_ylabel("characters")
    return _save(fig, path)


def plot_success_by_height(path: str | os.PathLike, metrics: dict, morphologies, *, bins: int = 6) -> Path:
    """Fraction of fallen characters that stood up again, per standing-height bin.

    Args:
        path: Output PNG.
        metrics: Per-character metrics with ``time_fallen`` and ``time_stood``.
        morphologies: Per-character :class:`~crowdrise.humanoid.Morphology`.
        bins: Number of height bins.
    """
    plt = _pyplot()
    height = np.array([m.height for m in morphologies], dtype=np.float64)
    fallen = np.isfinite(_valid(metrics["time_fallen"]))
    stood = np.isfinite(_valid(metrics["time_stood"])) & fallen
    lo, hi = (height.min(), height.max()) if len(height) else (0.0, 1.0)
    edges = np.linspace(lo, hi if hi > lo else lo + 0.1, bins + 1)
    idx = np.clip(np.digitize(height, edges) - 1, 0, bins - 1)
    falls = np.bincount(idx[fallen], minlength=bins)
    ups = np.bincount(idx[stood], minlength=bins)
    rate = np.divide(ups, falls, out=np.full(bins, np.nan), where=falls > 0)
    fig, ax = plt.subplots(figsize=(6, 4))
    centers = 0.5 * (edges[:-1] + edges[1:])
    ax.bar(centers, np.nan_to_num(rate), width=0.9 * (edges[1] - edges[0]), color=phase_color(RisePhase.STANDING))
    for x, r, f in zip(centers, rate, falls, strict=True):
        ax.text(x, (0.0 if np.isnan(r) else r) + 0.02, f"n={f}", ha="center", fontsize=8)
    ax.set_ylim(0.0, 1.1)
    ax.set_xlabel("standing height [m]")
    ax.set_ylabel("stood up / fallen")
    ax.set_title("Rise success by body height")
    return _save(fig, path)
