"""PNG panels of Figure 2 from saved runs (matplotlib, Agg backend)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .agents import AgentConfig

__all__ = ["plot_figure2", "smooth"]


def smooth(y: np.ndarray, window: int) -> np.ndarray:
    """A centred moving average that ignores NaNs (for display only)."""
    if window <= 1 or len(y) < 2:
        return y
    valid = ~np.isnan(y)
    kernel = np.ones(window)
    num = np.convolve(np.where(valid, y, 0.0), kernel, mode="same")
    den = np.convolve(valid.astype(float), kernel, mode="same")
    return np.divide(num, den, out=np.full_like(num, np.nan), where=den > 0)


def _band(ax, x, values, label, color, window):
    from .figure2 import mean_band

    mean, half = mean_band(values)
    mean, half = smooth(mean, window), smooth(half, window)
    ax.plot(x, mean, label=label, color=color)
    ax.fill_between(x, mean - half, mean + half, color=color, alpha=0.2, linewidth=0)


def plot_figure2(results: dict, config: AgentConfig, out: Path) -> list[Path]:
    """Write figure2a.png, figure2b.png, figure2c.png and figure2.png (all three) into ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .figure2 import _returns, identification_updates

    out = Path(out)
    runs = len(results["DOS"])
    colors = {"DOS": "tab:red", "IF": "tab:blue", "IFgreedy": "tab:green"}
    paths = []

    def identification_panel(ax, pointer, letter):
        for a in ("DOS", "IF"):
            u = identification_updates(results[a], pointer)
            blocks = np.arange(1, u.shape[1] + 1)
            _band(ax, blocks, u, a, colors[a], window=max(1, u.shape[1] // 20))
        ax.set_xlabel("role block (10 episodes)")
        ax.set_ylabel(f"weight updates to identify the {pointer}")
        ax.set_title(f"({letter}) {pointer}: updates to identify, mean of {runs} runs, 95% band")
        ax.legend()

    def performance_panel(ax):
        dos = np.stack([r["returns"] for r in results["DOS"]])
        _band(ax, np.arange(1, dos.shape[1] + 1), dos, "DOS", colors["DOS"], window=max(1, dos.shape[1] // 25))
        for which in ("IF", "IFgreedy"):
            values = _returns(results["IF"], which)
            every = config.greedy_every
            episodes = (np.arange(values.shape[1]) + 1) * every if which == "IFgreedy" else np.flatnonzero((np.arange(config.episodes) + 1) % every != 0)[: values.shape[1]] + 1
            _band(ax, episodes, values, which, colors[which], window=max(1, values.shape[1] // 25))
        ax.set_xlabel("game-world episode")
        ax.set_ylabel("return per episode")
        ax.set_title(f"(c) performance, mean of {runs} runs, 95% band (smoothed for display)")
        ax.legend()

    panels = [("figure2a.png", lambda ax: identification_panel(ax, "delayer", "a")),
              ("figure2b.png", lambda ax: identification_panel(ax, "retriever", "b")),
              ("figure2c.png", performance_panel)]
    for name, draw in panels:
        fig, ax = plt.subplots(figsize=(7, 4.5), dpi=110)
        draw(ax)
        fig.tight_layout()
        fig.savefig(out / name)
        plt.close(fig)
        paths.append(out / name)
    fig, axes = plt.subplots(1, 3, figsize=(19, 5), dpi=90)
    for ax, (_, draw) in zip(axes, panels):
        draw(ax)
    fig.tight_layout()
    fig.savefig(out / "figure2.png")
    plt.close(fig)
    paths.append(out / "figure2.png")
    return paths
