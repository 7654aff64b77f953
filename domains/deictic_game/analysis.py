"""Figure 2's numbers, as pure functions of the saved runs: identification figures, returns, and
the paper's four claims with 95% intervals.

The paper's episode axis (§5, Figure 2) starts with DOS's ``nlearn`` training episodes: IF and
IFgreedy run ``nlearn + episodes`` episodes, DOS ``nlearn`` in the option MDP and then
``episodes`` in the game world.  The *game-world window* is the last ``episodes`` episodes of
the axis, where DOS and IF act in the same world; the claims compare them there.

Intervals are those of :mod:`inference.run_statistics` (Student-t over runs; Welch for differences).
"""

from __future__ import annotations

import numpy as np

from inference.run_statistics import (
    CAUSES,
    Estimate,
    block_table,
    censored_matrix,
    difference,
    estimate,
    nanmean_rows,
    ratio,
    returns_matrix,
    through_episode_matrix,
    updates_matrix,
)

__all__ = [
    "Estimate",
    "block_table",
    "estimate",
    "identification_summary",
    "performance_summary",
    "claims",
    "counting_units",
    "format_summary",
    "returns_matrix",
    "updates_matrix",
    "CAUSES",
]

POINTERS = ("delayer", "retriever")
DECLARED_ROOM = "10x10"  # settings.DECLARED_ROOM (analysis reads saved runs only: it imports no settings)
#: The paper's numbers (§5, Figure 2), for the summary's last column.
PAPER = {"delayer": "≈450", "retriever": "≈1250"}
#: Equivalence margins for "about the same" (the usual 80–125 % rule for a ratio of means).
EQUIVALENT = (0.8, 1.25)


def _quarters(n: int) -> list[slice]:
    edges = np.linspace(0, n, 5).round().astype(int)
    return [slice(edges[i], edges[i + 1]) for i in range(4)]


def _block_stats(runs: list[dict], pointer: str, blocks: slice) -> dict:
    """Identification figures of one pointer over a range of blocks."""
    how = block_table(runs, pointer, "how")[:, blocks]
    told = how == 2
    found = (how >= 0) & ~told
    correct = block_table(runs, pointer, "correct")[:, blocks].astype(bool)
    top = block_table(runs, pointer, "top_at_event")[:, blocks]
    truth = block_table(runs, pointer, "truth")[:, blocks]
    good = block_table(runs, pointer, "for_good")[:, blocks].astype(float)
    good[(good < 0) | told] = np.nan
    events = (top >= 0) & ~told
    counts = {name: int((how == k).sum()) for k, name in CAUSES.items()}
    per_run = lambda mask, values: nanmean_rows(np.where(mask, values, np.nan))
    return {
        "blocks": int(how.size),
        "identified by": counts,
        "updates to identify": estimate(nanmean_rows(updates_matrix(runs, pointer)[:, blocks])),
        "updates, every block (censored)": estimate(nanmean_rows(censored_matrix(runs, pointer)[:, blocks])),
        "updates through the identifying episode": estimate(nanmean_rows(through_episode_matrix(runs, pointer)[:, blocks])),
        "accuracy": estimate(per_run(found, correct.astype(float))),
        "weights' top right at the event": estimate(per_run(events, (top == truth).astype(float))),
        "updates until the true one holds 0.9 for good": estimate(nanmean_rows(good)),
        "blocks where it does": int(np.isfinite(good).sum()),
        "never identified": counts["never"],
    }


def identification_summary(results: dict[str, list[dict]]) -> dict:
    """Per algorithm and pointer: the figures over all blocks and by quarter of the run."""
    out = {}
    for algorithm, runs in results.items():
        out[algorithm] = {}
        for pointer in POINTERS:
            n = block_table(runs, pointer, "how").shape[1]
            out[algorithm][pointer] = {
                "all": _block_stats(runs, pointer, slice(0, n)),
                "quarters": [_block_stats(runs, pointer, q) for q in _quarters(n)],
            }
    return out


def _window(runs: list[dict], episodes: int, block_length: int) -> slice:
    """The blocks of an IF run that lie in the game-world window (its last ``episodes`` episodes)."""
    n = block_table(runs, "delayer", "how").shape[1]
    return slice(max(0, n - -(-episodes // block_length)), n)


def performance_summary(results: dict[str, list[dict]], episodes: int) -> dict:
    """Mean return per run over the game-world window and over the last fifth of each run's axis."""
    out = {}
    for which, runs in (("DOS", results["DOS"]), ("IF", results["IF"]), ("IFgreedy", results["IF"])):
        values, at = returns_matrix(runs, which)
        total = at[-1] if which == "DOS" else len(runs[0]["returns"])
        window = at > total - episodes
        fifth = at > total - max(1, total // 5)
        out[which] = {
            "game-world window": estimate(values[:, window].mean(axis=1)),
            "last fifth": estimate(values[:, fifth].mean(axis=1)),
            "mean steps": round(float(np.mean([r["greedy_steps" if which == "IFgreedy" else "steps"].mean() for r in runs])), 1),
        }
    learning = [r["learning_returns"] for r in results["DOS"] if len(r["learning_returns"])]
    out["DOS learning phase, last fifth"] = estimate([l[-max(1, len(l) // 5) :].mean() for l in learning]) if learning else None
    return out


def claims(results: dict[str, list[dict]], episodes: int, block_length: int) -> list[dict]:
    """The paper's four claims (§5), each with our number, its 95% interval and a verdict."""
    dos, ifr = results["DOS"], results["IF"]
    window = _window(ifr, episodes, block_length)
    updates = lambda runs, p, blocks=slice(None): estimate(nanmean_rows(updates_matrix(runs, p)[:, blocks]))
    d_dos, d_if = updates(dos, "delayer"), updates(ifr, "delayer", window)
    r_dos, r_if = updates(dos, "retriever"), updates(ifr, "retriever", window)
    quarters = _quarters(updates_matrix(ifr, "retriever").shape[1])
    r_first, r_last = updates(ifr, "retriever", quarters[0]), updates(ifr, "retriever", quarters[-1])
    censored = lambda runs, blocks=slice(None): estimate(nanmean_rows(censored_matrix(runs, "retriever")[:, blocks]))
    falls_censored = difference(censored(ifr, quarters[0]), censored(ifr, quarters[-1]))
    below_censored = difference(censored(dos), censored(ifr, window))
    perf = performance_summary(results, episodes)
    delayer_ratio = ratio(d_if, d_dos)
    fewer = [difference(r_dos, d_dos), difference(r_if, d_if)]
    falls, below = difference(r_first, r_last), difference(r_dos, r_if)
    above = [difference(perf[w]["game-world window"], perf["DOS"]["game-world window"]) for w in ("IF", "IFgreedy")]
    return [
        {
            "claim": "1. the delayer takes about as many weight updates to identify with IF as with DOS (Fig. 2a)",
            "measure": "IF / DOS, mean updates to identify the delayer, game-world window",
            "value": delayer_ratio,
            "reproduced": bool(EQUIVALENT[0] <= delayer_ratio.low and delayer_ratio.high <= EQUIVALENT[1]),
            "rule": f"the 95% interval lies within {EQUIVALENT[0]}–{EQUIVALENT[1]}",
        },
        {
            "claim": "2. the delayer is identified in fewer updates than the retriever (≈450 vs ≈1250)",
            "measure": "retriever − delayer updates: DOS; IF (game-world window)",
            "value": fewer,
            "reproduced": bool(all(f.low > 0 for f in fewer)),
            "rule": "both 95% intervals lie above 0",
        },
        {
            "claim": "3. IF's retriever count falls as IF learns and ends below DOS's (Fig. 2b)",
            "measure": "IF first − last quarter; DOS − IF (game-world window)",
            "value": [falls, below],
            "reproduced": bool(falls.low > 0 and below.low > 0),
            "rule": "both 95% intervals lie above 0",
            "censored": {
                "measure": "the same, every block counted (told blocks censored at the instruction, unidentified ones at the block's end)",
                "value": [falls_censored, below_censored],
            },
        },
        {
            "claim": "4. IF and IFgreedy perform above DOS (Fig. 2c)",
            "measure": "mean return, game-world window: IF − DOS; IFgreedy − DOS",
            "value": above,
            "reproduced": bool(all(a.low > 0 for a in above)),
            "rule": "both 95% intervals lie above 0",
        },
    ]


def counting_units(results: dict[str, list[dict]], episodes: int, block_length: int) -> dict:
    """Per algorithm (IF over the game-world window) and counting unit: the delayer's and the
    retriever's mean count and the ratio retriever / delayer (the paper's ≈1250 / ≈450 ≈ 2.8)."""
    window = _window(results["IF"], episodes, block_length)
    out = {}
    for unit, matrix in (("per step", updates_matrix), ("through the identifying episode", through_episode_matrix)):
        out[unit] = {}
        for algorithm, blocks in (("DOS", slice(None)), ("IF", window)):
            counts = {p: estimate(nanmean_rows(matrix(results[algorithm], p)[:, blocks])) for p in POINTERS}
            out[unit][algorithm] = {**counts, "retriever / delayer": ratio(counts["retriever"], counts["delayer"])}
    return out


# --- the text ------------------------------------------------------------------------------------------------------
def _values(v) -> str:
    return "; ".join(e.text(2) for e in v) if isinstance(v, list) else v.text(2)


def format_summary(summary: dict) -> str:
    """The summary table: identification per algorithm and pointer by quarter, returns, claims."""
    s = summary["settings"]
    lines = [
        f"Figure 2 — {summary['runs']} runs per algorithm; NLEARN {s['nlearn']}, game-world episodes {s['episodes']} "
        f"(IF runs {s['nlearn'] + s['episodes']}); identify {s['identify']}, likelihood {s['likelihood']}, forgetting {s['forgetting']}; "
        f"instruction probability {s['instruction_prob']}, each for its {s.get('instruction_scope', 'block')}"
        + (f"; room {s['room']}" if s.get("room", DECLARED_ROOM) != DECLARED_ROOM else ""),
        "Updates are eq. 3 updates, one per world step while the pointer is unidentified, per 10-episode role block;",
        "[a, b] are 95% intervals over runs; quarters are quarters of each algorithm's blocks.",
        "",
    ]
    rows = [
        ("updates to identify", "updates to identify", 1),
        ("  every block (censored)", "updates, every block (censored)", 1),
        ("  through the identifying episode", "updates through the identifying episode", 1),
        ("identification accuracy", "accuracy", 3),
        ("weights' top right at the event", "weights' top right at the event", 3),
        ("updates until true >= 0.9 for good", "updates until the true one holds 0.9 for good", 1),
    ]
    for pointer in POINTERS:
        lines.append(f"{pointer} (paper: {PAPER[pointer]} updates)")
        lines.append(f"  {'':36} {'all':>24} {'1st quarter':>24} {'last quarter':>24}")
        for algorithm in ("DOS", "IF"):
            entry = summary["identification"][algorithm][pointer]
            for label, key, digits in rows:
                cells = [entry["all"][key], entry["quarters"][0][key], entry["quarters"][-1][key]]
                lines.append(f"  {algorithm + ' ' + label:36} " + " ".join(f"{_cell(c, digits):>24}" for c in cells))
            by = entry["all"]["identified by"]
            lines.append(f"  {algorithm} blocks: {entry['all']['blocks']}; identified by " + ", ".join(f"{k} {v}" for k, v in by.items()))
        lines.append("")
    perf = summary["performance"]
    lines.append(f"  {'return per episode':36} {'game-world window':>24} {'last fifth':>24} {'mean steps':>12}")
    for which in ("DOS", "IF", "IFgreedy"):
        p = perf[which]
        lines.append(f"  {which:36} {_cell(p['game-world window'], 3):>24} {_cell(p['last fifth'], 3):>24} {p['mean steps']:>12}")
    if perf.get("DOS learning phase, last fifth"):
        lines.append(f"  {'DOS learning phase (option MDP)':36} {'':>24} {_cell(perf['DOS learning phase, last fifth'], 3):>24}")
    if "counting units" in summary:
        lines += ["", "Counting units (IF over the game-world window; the paper: delayer ≈450, retriever ≈1250, ratio ≈2.8):"]
        for unit, by in summary["counting units"].items():
            for algorithm, c in by.items():
                lines.append(
                    f"  {unit + ', ' + algorithm:44} delayer {_cell(c['delayer'], 1)}, retriever {_cell(c['retriever'], 1)}, "
                    f"retriever / delayer {_cell(c['retriever / delayer'], 2)}"
                )
    lines += ["", "The paper's claims (each reproduced when its rule holds):"]
    for c in summary["claims"]:
        verdict = "reproduced" if c["reproduced"] else "NOT reproduced"
        lines.append(f"  {c['claim']}")
        lines.append(f"      {verdict}: {c['measure']} = {c['text']}")
        lines.append(f"      rule: reproduced when {c['rule']}")
        if "censored" in c:
            lines.append(f"      {c['censored']['measure']}: {c['censored']['text']}")
    lines.append(f"wall time of this invocation: {summary['wall_seconds_this_invocation']} s")
    return "\n".join(lines)


def _cell(value, digits: int) -> str:
    if isinstance(value, dict):  # from JSON
        if value["mean"] is None:
            return "-"
        lo, hi = value["ci95"]
        return f"{value['mean']:.{digits}f}" + (f" [{lo:.{digits}f}, {hi:.{digits}f}]" if lo is not None else "")
    return value.text(digits)


def to_json(value):
    """Estimates (and lists of them) as JSON-ready dictionaries, recursively."""
    if isinstance(value, Estimate):
        return value.as_dict()
    if isinstance(value, dict):
        return {k: to_json(v) for k, v in value.items()}
    if isinstance(value, list):
        return [to_json(v) for v in value]
    return value
