"""PNG panels of Figure 2 from saved runs (matplotlib's Figure API, no pyplot), on the paper's episode axis:
DOS's ``nlearn`` training episodes first, then the game world, where IF has been playing all along."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fmdp.files import atomic_path

from inference.agents import AgentConfig
from inference.run_statistics import mean_band, returns_matrix, smooth, updates_matrix

__all__ = ["plot_figure2"]

COLORS = {"DOS": "tab:red", "IF": "tab:blue", "IFgreedy": "tab:green"}


def _band(ax, x, values, label, color, window):
    mean, half = mean_band(values)
    mean, half = smooth(mean, window), smooth(half, window)
    ax.plot(x, mean, label=label, color=color, lw=1.2)
    ax.fill_between(x, mean - half, mean + half, color=color, alpha=0.2, linewidth=0)


def plot_figure2(results: dict, config: AgentConfig, out: Path) -> list[Path]:
    """Write figure2a.png, figure2b.png, figure2c.png and figure2.png (all three) into ``out``."""
    from matplotlib.figure import Figure  # no pyplot: the caller's backend stays as it is

    out = Path(out)
    runs = len(results["DOS"])
    block = int(results["IF"][0]["role_block"])
    paths = []

    def learning_line(ax):
        if config.nlearn:
            ax.axvline(config.nlearn, color="grey", ls="--", lw=0.8)
            ax.text(config.nlearn, ax.get_ylim()[1], " DOS enters the game world", va="top", fontsize=8, color="grey")

    def identification_panel(ax, pointer, letter):
        for a, offset in (("DOS", config.nlearn), ("IF", 0)):
            u = updates_matrix(results[a], pointer)
            episodes = offset + block * np.arange(u.shape[1]) + 1
            _band(ax, episodes, u, a, COLORS[a], window=max(1, u.shape[1] // 40))
        ax.set_xlabel("episode (the paper's axis: DOS's training episodes first)")
        ax.set_ylabel(f"eq. 3 updates to identify the {pointer}")
        ax.set_title(f"({letter}) {pointer}: updates to identify per 10-episode block, mean of {runs} runs, 95% band", fontsize=9)
        ax.legend()
        learning_line(ax)

    def performance_panel(ax):
        dos, at = returns_matrix(results["DOS"], "DOS")
        learning = np.stack([r["learning_returns"] for r in results["DOS"]]) if config.nlearn else np.zeros((runs, 0))
        axis = np.concatenate([learning, dos], axis=1)
        _band(
            ax,
            np.arange(1, axis.shape[1] + 1),
            axis,
            "DOS (option MDP, then game world)",
            COLORS["DOS"],
            window=max(1, axis.shape[1] // 60),
        )
        for which in ("IF", "IFgreedy"):
            values, episodes = returns_matrix(results["IF"], which)
            _band(ax, episodes, values, which, COLORS[which], window=max(1, values.shape[1] // 60))
        ax.set_xlabel("episode")
        ax.set_ylabel("return per episode")
        ax.set_title(f"(c) performance, mean of {runs} runs, 95% band (smoothed for display)", fontsize=9)
        ax.legend(loc="upper left")
        learning_line(ax)

    panels = [
        ("figure2a.png", lambda ax: identification_panel(ax, "delayer", "a")),
        ("figure2b.png", lambda ax: identification_panel(ax, "retriever", "b")),
        ("figure2c.png", performance_panel),
    ]
    for name, draw in panels:
        fig = Figure(figsize=(7.5, 4.5), dpi=110)
        ax = fig.subplots()
        draw(ax)
        fig.tight_layout()
        with atomic_path(out / name) as tmp:
            fig.savefig(tmp, format="png")
        paths.append(out / name)
    fig = Figure(figsize=(20, 5), dpi=90)
    axes = fig.subplots(1, 3)
    for ax, (_, draw) in zip(axes, panels):
        draw(ax)
    fig.tight_layout()
    with atomic_path(out / "figure2.png") as tmp:
        fig.savefig(tmp, format="png")
    paths.append(out / "figure2.png")
    return paths
