"""Curves over runs for display: a moving average that ignores NaNs, the mean over runs with its
95% band, and PNG panels of several settings' curves (matplotlib's Figure API: no global backend is changed)."""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from scipy import stats

from fmdp.files import atomic_path

__all__ = ["smooth", "mean_band", "plot_panels"]

COLORS = ("tab:red", "tab:blue", "tab:green", "tab:gray", "tab:purple", "tab:orange")


def smooth(y: np.ndarray, window: int) -> np.ndarray:
    """A centred moving average that ignores NaNs (for display only)."""
    if window <= 1 or len(y) < 2:
        return y
    valid = ~np.isnan(y)
    kernel = np.ones(window)
    num = np.convolve(np.where(valid, y, 0.0), kernel, mode="same")
    den = np.convolve(valid.astype(float), kernel, mode="same")
    return np.divide(num, den, out=np.full_like(num, np.nan), where=den > 0)


def mean_band(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per column: the mean over runs (NaNs ignored) and the half-width of its 95% band
    (Student's t₀.₉₇₅(n − 1) standard errors, as :func:`inference.run_statistics.estimate`)."""
    n = np.sum(~np.isnan(values), axis=0)
    with warnings.catch_warnings():  # columns with fewer than two values have no band: NaN, said here once
        warnings.simplefilter("ignore", RuntimeWarning)
        mean = np.nanmean(values, axis=0)
        sd = np.nanstd(values, axis=0, ddof=1)
    quantile = stats.t.ppf(0.975, np.maximum(n - 1, 1))
    return mean, quantile * np.divide(sd, np.sqrt(n), out=np.full_like(mean, np.nan), where=n > 1)


def plot_panels(
    panels: Mapping[str, Mapping[str, Sequence[tuple[np.ndarray, np.ndarray]]]], path: Path, ylabel: str = "return per episode"
) -> Path:
    """One panel per setting: per label, the mean of its runs' (x, y) curves with a 95% band
    (runs of one label share x), smoothed over about 1% of the axis for display."""
    from matplotlib.figure import Figure  # no pyplot: the caller's backend stays as it is

    columns = min(3, len(panels))
    rows = -(-len(panels) // columns)
    fig = Figure(figsize=(4.5 * columns, 3.3 * rows))
    axes = fig.subplots(rows, columns, squeeze=False, sharey=True)
    labels = sorted({label for curves in panels.values() for label in curves})
    for ax, (title, curves) in zip(axes.flat, panels.items()):
        for label, runs in curves.items():
            n = min(len(x) for x, _ in runs)
            x, values = runs[0][0][:n], np.stack([y[:n] for _, y in runs])
            mean, half = mean_band(values)
            window = max(1, n // 100)
            mean, half = smooth(mean, window), smooth(half, window)
            color = COLORS[labels.index(label) % len(COLORS)]
            ax.plot(x, mean, label=label, color=color, lw=1.1)
            ax.fill_between(x, mean - half, mean + half, color=color, alpha=0.2, linewidth=0)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("episode")
    for ax in axes[:, 0]:
        ax.set_ylabel(ylabel)
    for ax in list(axes.flat)[len(panels) :]:
        ax.set_visible(False)
    axes.flat[0].legend(frameon=False, fontsize=8)
    fig.tight_layout()
    with atomic_path(Path(path)) as tmp, open(tmp, "wb") as f:
        fig.savefig(f, format="png", dpi=100)
    return Path(path)


def plot_estimates(settings: Mapping[str, Mapping[str, object]], path: Path) -> Path:
    """One panel per measure: its mean and 95% interval (``.mean``, ``.low``, ``.high``) at each
    setting, a dashed line at 0 (the claims' rules compare intervals with 0)."""
    from matplotlib.figure import Figure  # no pyplot: a notebook's backend stays as it is

    names = list(next(iter(settings.values())))
    columns = min(2, len(names))
    rows = -(-len(names) // columns)
    fig = Figure(figsize=(5.5 * columns, 3.2 * rows))
    axes = np.atleast_1d(fig.subplots(rows, columns, squeeze=False)).reshape(-1)
    x = np.arange(len(settings))
    for ax, name in zip(axes, names):
        estimates = [s[name] for s in settings.values()]
        mean = np.array([e.mean for e in estimates])
        low, high = np.array([e.low for e in estimates]), np.array([e.high for e in estimates])
        ax.errorbar(x, mean, yerr=[mean - low, high - mean], fmt="o", color=COLORS[0], capsize=3)
        ax.axhline(0.0, color="0.5", lw=0.8, ls="--")
        ax.set_xticks(x, list(settings), rotation=20, fontsize=7, ha="right")
        ax.set_title(name, fontsize=9)
    for ax in axes[len(names) :]:
        ax.set_visible(False)
    fig.tight_layout()
    with atomic_path(Path(path)) as tmp, open(tmp, "wb") as f:
        fig.savefig(f, format="png", dpi=110)
    return Path(path)
