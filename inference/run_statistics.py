"""Statistics of saved agent runs (:mod:`inference.agents`): per-block tables, means over runs
with 95% intervals, and the display helpers of the curves.

Intervals: each run gives one number (its mean over the blocks or episodes in question); the
interval is Student's t over runs, mean ± t₀.₉₇₅(n − 1) standard errors (with the 2–4 runs of the
quick presets the normal 1.96 would be far too narrow: t₀.₉₇₅(2) = 4.30); a difference of two
algorithms' means (their runs are independent) has standard error sqrt(se₁² + se₂²) and Welch's
degrees of freedom, and a ratio of means is judged on the log scale (delta method:
se(log m₁/m₂)² = (se₁/m₁)² + (se₂/m₂)², Welch's degrees of freedom on those terms).  Summaries
written before this rule (the committed ``docs/figure2`` and ``docs/instructions`` ones) used mean ± 1.96 se.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from scipy import stats

from fmdp.render.curves import mean_band, smooth  # the display helpers, shared with fmdp sweep

__all__ = [
    "Estimate",
    "estimate",
    "t_quantile",
    "difference",
    "ratio",
    "nanmean_rows",
    "block_table",
    "updates_matrix",
    "censored_matrix",
    "through_episode_matrix",
    "returns_matrix",
    "smooth",
    "mean_band",
    "run_metrics",
    "run_curve",
    "CAUSES",
]

#: The causes a run records per block (agents' ``{pointer}_how``), -1 = never identified.
CAUSES = {0: "weights", 1: "event", 2: "instruction", -1: "never"}


@dataclass(frozen=True)
class Estimate:
    """A mean over runs with its 95% interval (NaN when no run had a value)."""

    mean: float
    low: float
    high: float
    runs: int
    df: float = float("nan")  # the degrees of freedom of its Student-t interval

    @property
    def se(self) -> float:
        """The standard error the interval was built from."""
        return (self.high - self.low) / (2 * t_quantile(self.df))

    def as_dict(self) -> dict:
        """JSON-ready, at full precision: a summary printed from its JSON is the summary printed from the runs
        (rounded data would round twice)."""
        r = lambda v: None if not np.isfinite(v) else float(v)
        return {"mean": r(self.mean), "ci95": [r(self.low), r(self.high)], "runs": self.runs}

    def text(self, digits: int = 1) -> str:
        if not np.isfinite(self.mean):
            return "-"
        if not np.isfinite(self.low):
            return f"{self.mean:.{digits}f}"
        return f"{self.mean:.{digits}f} [{self.low:.{digits}f}, {self.high:.{digits}f}]"


def t_quantile(df: float) -> float:
    """t₀.₉₇₅ with ``df`` degrees of freedom (NaN without any)."""
    return float(stats.t.ppf(0.975, df)) if np.isfinite(df) and df > 0 else float("nan")


def _interval(mean: float, se: float, df: float, runs: int) -> Estimate:
    half = t_quantile(df) * se
    return Estimate(mean, mean - half, mean + half, runs, df)


def _welch(terms: list[tuple[float, float]]) -> float:
    """Welch–Satterthwaite degrees of freedom of a sum of independent (variance, df) terms."""
    total = sum(v for v, _ in terms)
    return total**2 / sum(v**2 / df for v, df in terms) if total > 0 else min(df for _, df in terms)


def estimate(per_run: np.ndarray) -> Estimate:
    """Mean over runs of per-run values (NaNs dropped) and its 95% Student-t interval."""
    v = np.asarray(per_run, dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return Estimate(np.nan, np.nan, np.nan, 0)
    mean = float(v.mean())
    if v.size < 2:
        return Estimate(mean, np.nan, np.nan, 1)
    return _interval(mean, float(v.std(ddof=1)) / np.sqrt(v.size), v.size - 1, int(v.size))


def difference(a: Estimate, b: Estimate) -> Estimate:
    """a − b for independent estimates (Welch)."""
    return _interval(a.mean - b.mean, float(np.hypot(a.se, b.se)), _welch([(a.se**2, a.df), (b.se**2, b.df)]), min(a.runs, b.runs))


def ratio(a: Estimate, b: Estimate) -> Estimate:
    """a / b for independent positive estimates (delta method on the log scale)."""
    if not (a.mean > 0 and b.mean > 0):
        return Estimate(np.nan, np.nan, np.nan, 0)
    terms = [((a.se / a.mean) ** 2, a.df), ((b.se / b.mean) ** 2, b.df)]
    log = _interval(float(np.log(a.mean / b.mean)), float(np.sqrt(sum(v for v, _ in terms))), _welch(terms), min(a.runs, b.runs))
    return Estimate(a.mean / b.mean, float(np.exp(log.low)), float(np.exp(log.high)), log.runs, log.df)


def nanmean_rows(values: np.ndarray) -> np.ndarray:
    with warnings.catch_warnings():  # a run with no value in the selection gives NaN, said in the counts
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmean(values, axis=1)


# --- per-block tables -------------------------------------------------------------------------------------
def block_table(runs: list[dict], pointer: str, stat: str) -> np.ndarray:
    """(runs, blocks) of one recorded statistic (blocks are the same in every run of an algorithm)."""
    return np.stack([np.asarray(r[f"{pointer}_{stat}"]) for r in runs])


def updates_matrix(runs: list[dict], pointer: str) -> np.ndarray:
    """(runs, blocks) eq. 3 updates to identify ``pointer``; NaN where it was never identified or
    an instruction identified it (which says nothing about the weights)."""
    u = block_table(runs, pointer, "updates").astype(float)
    how = block_table(runs, pointer, "how")
    u[(how < 0) | (how == 2)] = np.nan
    return u


def censored_matrix(runs: list[dict], pointer: str) -> np.ndarray:
    """(runs, blocks) eq. 3 updates to identify ``pointer``, every block included: where the
    teacher named it first, the updates made until the instruction; where it was never identified,
    the block's updates — counts censored there, so lower bounds of what the weights would have
    needed (unlike :func:`updates_matrix`, not biased towards the blocks identified quickly)."""
    u = block_table(runs, pointer, "updates").astype(float)
    how = block_table(runs, pointer, "how")
    told, never = how == 2, how < 0
    u[told] = block_table(runs, pointer, "told_after")[told]
    u[never] = block_table(runs, pointer, "block_updates")[never]
    return u


def through_episode_matrix(runs: list[dict], pointer: str) -> np.ndarray:
    """(runs, blocks) the episode-granularity count: the updates before the episode in which the
    weights or an event identified ``pointer``, plus that episode's steps (as if its weights were
    updated to the episode's end); NaN where neither identified it."""
    u = block_table(runs, pointer, "through_episode").astype(float)
    how = block_table(runs, pointer, "how")
    u[(how < 0) | (how == 2)] = np.nan
    return u


def returns_matrix(runs: list[dict], which: str) -> tuple[np.ndarray, np.ndarray]:
    """(runs, episodes) returns of DOS (its game-world episodes), IF or IFgreedy (IF's evaluation
    episodes, at the IF episode after which each was played), and their episode numbers on the run's
    own axis (1-based; the same in every run)."""
    if which == "IFgreedy":
        return np.stack([r["greedy_returns"] for r in runs]), np.asarray(runs[0]["greedy_at"])
    values = np.stack([r["returns"] for r in runs])
    return values, np.arange(1, values.shape[1] + 1)


# --- one row and one curve per run, for fmdp sweep ------------------------------------------------------------
def run_metrics(arrays: dict, label: str, settings: dict) -> dict[str, float]:
    """A run of :mod:`inference.agents` in numbers: its mean return over the world window (the
    last ``episodes`` episodes; IF's greedy episodes apart), and per pointer the mean eq. 3 updates
    to identify and the share identified right (over the blocks the weights or an event decided)."""
    returns = np.asarray(arrays["returns"], dtype=float)
    start = len(returns) - int(settings.get("episodes", len(returns)))
    out = {"return": float(returns[start:].mean()) if start < len(returns) else float("nan")}
    if len(arrays.get("greedy_returns", ())):
        greedy = np.asarray(arrays["greedy_returns"], dtype=float)[np.asarray(arrays["greedy_at"]) > start]
        out["greedy return"] = float(greedy.mean()) if len(greedy) else float("nan")
    for key in sorted(k for k in arrays if k.endswith("_how")):
        pointer = key[: -len("_how")]
        how = np.asarray(arrays[key])
        decided = (how == 0) | (how == 1)
        updates = np.asarray(arrays[f"{pointer}_updates"], dtype=float)
        out[f"{pointer} updates"] = float(updates[decided].mean()) if decided.any() else float("nan")
        out[f"{pointer} right"] = float(np.asarray(arrays[f"{pointer}_correct"])[decided].mean()) if decided.any() else float("nan")
    return out


def run_curve(arrays: dict, label: str, settings: dict) -> tuple[np.ndarray, np.ndarray]:
    """A run's return per episode on the common axis (DOS: its option-MDP learning returns first)."""
    y = np.concatenate([arrays.get("learning_returns", np.zeros(0)), arrays["returns"]]).astype(float)
    return np.arange(1, len(y) + 1), y
