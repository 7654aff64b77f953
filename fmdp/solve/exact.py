"""Exact solution of small factored MDPs: finite-horizon backward induction or discounted value
iteration, with the optimal, the uniform-random and a fixed-action policy evaluated alongside.

The expected next value Σ_s' P(s' | s, a) V(s') is computed flat (P[a] @ V) when the explicit
P[A, S, S] fits in memory, and otherwise by factored contraction: V as a tensor over the next-state
features, contracted with one CPT at a time (eq. 2 makes P a product of CPTs), which needs only
|S|-sized arrays — the order of the contraction is chosen by ``opt_einsum``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from fmdp.errors import DomainError
from fmdp.model.flat import expected_rewards
from fmdp.model.mdp import FLAT_LIMIT_BYTES, StructuredMDP
from fmdp.solve.policy import MAX_POLICY_ENTRIES, Policy

__all__ = ["Solution", "SolveCost", "solve", "solve_cost", "expected_next_value"]

#: Largest state space the solver enumerates (V and R are |S|-sized arrays).
MAX_STATES = 1 << 24
#: Above this size of P[A, S, S] the solver contracts CPTs instead (building P is then the slow part).
FLAT_SOLVER_BYTES = 256 * 1024**2
MAX_EXPECTED_REWARD_PAIRS = 2**28  # (s, s') pairs enumerated for E[R(s, a, s')]


@dataclass(frozen=True)
class Solution:
    """V*(s0) and friends; values are expectations over the initial distribution."""

    value: float
    first_action: str
    random_value: float
    fixed_action: str | None
    fixed_value: float | None
    method: str  # "flat" or "factored"
    horizon: int | None
    discount: float
    iterations: int
    values: np.ndarray  # V* of every state (flat-index order)
    q: np.ndarray  # (A, S) action values of the last backup (-inf where (s, a) is not in ψ)
    policy: Policy | None = None  # the greedy policy, when asked for (solve(..., policy=True))


# The cost model of :func:`solve_cost`, fitted on one core of the machines fmdp is developed on:
# a guide printed before a solve starts; the running ETA measures.
SECONDS_PER_FLOP = 1.0e-9  # flat: P[a] @ V, a memory-bound dense product
SECONDS_PER_CONTRACTION_FLOP = 4.0e-9  # factored: opt_einsum's tensordots and their transposes
SECONDS_PER_CONTRACTION = 150e-6  # opt_einsum's cost per pairwise contraction, whatever its size
SECONDS_PER_FLAT_ENTRY = 45e-9  # building P[A, S, S]: per entry and per CPD
SECONDS_PER_STATE_ACTION = 60e-9  # rewards and ψ: per (s, a) and per feature


@dataclass(frozen=True)
class SolveCost:
    """What :func:`solve` will do, known before it starts: the size, the backups and their cost."""

    states: int
    actions: int
    method: str  # "flat" or "factored"
    backups: int  # backups of V (at most, for value iteration)
    bounded: bool  # False: value iteration, which may stop earlier on its residual
    setup_seconds: float  # the rewards, ψ and (flat) P[A, S, S], estimated
    backup_seconds: float  # one backup of the three policies' values over every action, estimated

    @property
    def seconds(self) -> float:
        return self.setup_seconds + self.backups * self.backup_seconds


def solve_cost(
    mdp: StructuredMDP,
    horizon: int | None = None,
    discount: float | None = None,
    tolerance: float = 1e-8,
    max_bytes: int = FLAT_SOLVER_BYTES,
    max_iterations: int = 100_000,
) -> SolveCost:
    """The cost of ``solve(mdp, horizon, discount, ...)``, estimated before it runs.

    A backup evaluates the optimal, the uniform-random and a fixed policy: 3 expected next values
    per action, each S² multiply-adds flat, or opt_einsum's optimal contraction (its flops and
    one fixed cost per pairwise contraction) factored.  Value iteration's count is the bound
    log(ε(1-γ)/2γ / span) / log γ of its stopping rule, span bounding R's."""
    s, a, m = int(mdp.space.size), len(mdp.actions), len(mdp.space)
    gamma = mdp.discount if discount is None else discount
    h = (mdp.horizon if discount is None else None) if horizon is None else horizon
    flat = mdp.flat_bytes() <= max_bytes
    setup = a * s * m * SECONDS_PER_STATE_ACTION
    if flat:
        cpds = max(len(net.cpds) for net in mdp.networks.values())
        setup += a * float(s) * s * cpds * SECONDS_PER_FLAT_ENTRY
        backup = 3 * a * float(s) * s * SECONDS_PER_FLOP
    else:
        backup = 3 * sum(_contraction_seconds(mdp, k) for k in range(a))
    if h is not None:
        backups = int(h)
    elif not gamma < 1:
        backups = max_iterations
    else:
        span = max(sum(float(np.abs(term.table).max()) for term in mdp.rewards), 1e-12)
        bound = np.log(tolerance * (1 - gamma) / (2 * max(gamma, 1e-12)) / span) / np.log(max(gamma, 1e-12))
        backups = int(min(max(np.ceil(bound), 1), max_iterations))
    return SolveCost(s, a, "flat" if flat else "factored", backups, h is not None, setup, backup)


def _contraction_seconds(mdp: StructuredMDP, action: int) -> float:
    """One factored expected next value under ``action``: opt_einsum's path, timed by the cost model."""
    import opt_einsum

    expression, shapes, _ = _contraction(mdp, mdp.actions[action])
    info = opt_einsum.contract_path(expression, *shapes, shapes=True)[1]
    return float(info.opt_cost) * SECONDS_PER_CONTRACTION_FLOP + len(shapes) * SECONDS_PER_CONTRACTION


def _initial(mdp: StructuredMDP, states: np.ndarray) -> np.ndarray:
    weights = np.ones(len(states))
    for factor in mdp.initial:
        weights *= factor.probability(states)
    return weights


def _contraction(mdp: StructuredMDP, action: str) -> tuple[str, list[tuple[int, ...]], list[np.ndarray]]:
    """The einsum of Σ_s' Π_i Prob(s'_i | Parents) V(s') under ``action``: expression, shapes, CPT operands."""
    import opt_einsum

    m = len(mdp.space)
    now = [opt_einsum.get_symbol(i) for i in range(m)]
    nxt = [opt_einsum.get_symbol(m + i) for i in range(m)]
    cards = [int(c) for c in mdp.space.cards]
    net = mdp.networks[action]
    # slice t, slice t+1 and auxiliary nodes each get a symbol; auxiliary ones are summed out
    # (their tables are deterministic, so the sum picks their value), as are slice t+1 ones
    symbol = {v.name: now[i] for i, v in enumerate(mdp.space)}
    symbol.update({v.name + "'": nxt[i] for i, v in enumerate(mdp.space)})
    symbol.update({a.name: opt_einsum.get_symbol(2 * m + k) for k, a in enumerate(net.auxiliary)})
    operands, subscripts = [], []
    for child, cpd in net.cpds.items():
        subscripts.append("".join(symbol[p] for p in cpd.parents) + symbol[net.node(child)])
        operands.append(cpd.table)
    read = set("".join(subscripts))
    for i, s in enumerate(now):  # a feature no CPT reads: the result is constant along it
        if s not in read:
            subscripts.append(s)
            operands.append(np.ones(cards[i]))
    expression = ",".join(subscripts) + "," + "".join(nxt) + "->" + "".join(now)
    return expression, [o.shape for o in operands] + [tuple(cards)], operands


def _factored_backup(mdp: StructuredMDP) -> Callable[[int, np.ndarray], np.ndarray]:
    """(a, V) -> Σ_s' Π_i Prob(s'_i | Parents) V(s'), contracting one CPT at a time."""
    import opt_einsum

    cards = [int(c) for c in mdp.space.cards]
    plans = []
    for action in mdp.actions:
        expression, shapes, operands = _contraction(mdp, action)
        plans.append((opt_einsum.contract_expression(expression, *shapes), operands))

    def backup(a: int, v: np.ndarray) -> np.ndarray:
        expression, operands = plans[a]
        return np.asarray(expression(*operands, v.reshape(cards))).reshape(-1)

    return backup


def expected_next_value(mdp: StructuredMDP, max_bytes: int = FLAT_LIMIT_BYTES) -> tuple[Callable[[int, np.ndarray], np.ndarray], str]:
    """A function (a, V) -> Σ_s' P(s'|s,a) V(s') for all s, flat if it fits in ``max_bytes``."""
    if mdp.flat_bytes() <= max_bytes:
        flat = mdp.to_flat(max_bytes)
        return (lambda a, v: flat.P[a] @ v), "flat"
    return _factored_backup(mdp), "factored"


def solve(
    mdp: StructuredMDP,
    horizon: int | None = None,
    discount: float | None = None,
    fixed_action: str | None = None,
    tolerance: float = 1e-8,
    max_bytes: int = FLAT_SOLVER_BYTES,
    max_iterations: int = 100_000,
    progress: Callable[[int, int | None, float], None] | None = None,
    stage: Callable[[str], None] | None = None,
    policy: bool = False,
) -> Solution:
    """Backward induction over ``horizon`` steps (default: the model's), or value iteration with
    ``discount`` when no horizon applies. Terminal states are absorbing with no reward.

    ``policy``: keep the greedy policy (:class:`fmdp.solve.policy.Policy`): per step for a finite
    horizon (the argmax of each backup), stationary (the last backup's argmax) when discounted.

    ``progress(done, total, residual)`` is called after every backup (total None for value
    iteration, which stops on the residual); ``stage(what)`` as each part of the set-up starts
    (the rewards, ψ, the transitions) and when the backups start."""
    stage = stage or (lambda what: None)
    if mdp.space.size > MAX_STATES:
        raise DomainError(f"solve {mdp.name}", f"at most {MAX_STATES:,} states for exact solution", f"{mdp.space.size:,}")
    if mdp.reward_reads_next_state and mdp.space.size**2 > MAX_EXPECTED_REWARD_PAIRS:
        raise DomainError(
            f"solve {mdp.name}",
            f"a reward R(s, a), or R(s, a, s') over at most {MAX_EXPECTED_REWARD_PAIRS:,} (s, s') pairs "
            "(its expectation over s' is enumerated)",
            f"R(s, a, s') over {mdp.space.size**2:,} pairs",
        )
    gamma = mdp.discount if discount is None else discount
    h = (mdp.horizon if discount is None else None) if horizon is None else horizon
    if h is None and not gamma < 1:
        raise DomainError(f"solve {mdp.name}", "a horizon, or a discount below 1", f"discount {gamma} and no horizon")
    states = mdp.space.all_values()
    n_actions = len(mdp.actions)
    stage("expected rewards over every (s, a)")
    rewards = np.stack([expected_rewards(mdp, a) for a in range(n_actions)])  # (A, S): E[R(s, a, s')] when R reads s'
    stage("ψ and the terminal states")
    admissible = np.stack([mdp.admissible_batch(states, a) for a in range(n_actions)])
    terminal = mdp.terminal_batch(states)
    rewards[:, terminal] = 0.0
    stage("P[A, S, S]" if mdp.flat_bytes() <= max_bytes else "the contraction plans")
    backup, method = expected_next_value(mdp, max_bytes)
    stage("backups")
    fixed = mdp.action_index(fixed_action) if fixed_action is not None else None
    if policy and (h or 1) * len(states) > MAX_POLICY_ENTRIES:
        raise DomainError(
            f"solve {mdp.name} --policy",
            f"a policy of at most {MAX_POLICY_ENTRIES:,} (step, state) entries",
            f"{h} steps x {len(states):,} states",
        )
    table = np.zeros(((h or 1), len(states)), dtype=Policy.action_dtype(n_actions)) if policy else None

    def q_values(v: np.ndarray) -> np.ndarray:
        v = np.where(terminal, 0.0, v)
        return np.stack([rewards[a] + gamma * backup(a, v) for a in range(n_actions)])  # (A, S)

    v_opt = np.zeros(len(states))
    v_rand = np.zeros(len(states))
    v_fixed = np.zeros(len(states))
    iterations = h if h is not None else max_iterations
    done = 0
    q = np.zeros((n_actions, len(states)))
    for done in range(1, iterations + 1):
        q = np.where(admissible, q_values(v_opt), -np.inf)  # Q with `done` steps to go
        new = np.where(terminal, 0.0, q.max(axis=0))
        if table is not None:  # the action at step h - done (the first step has h to go); stationary: the latest
            table[h - done if h is not None else 0] = np.where(terminal, 0, q.argmax(axis=0))
        q_r = q_values(v_rand)
        new_r = np.where(terminal, 0.0, np.where(admissible, q_r, 0.0).sum(axis=0) / admissible.sum(axis=0).clip(min=1))
        new_f = np.where(terminal, 0.0, q_values(v_fixed)[fixed]) if fixed is not None else v_fixed
        change = max(np.abs(new - v_opt).max(), np.abs(new_r - v_rand).max())
        v_opt, v_rand, v_fixed = new, new_r, new_f
        if progress is not None:
            progress(done, h, float(change))
        if h is None and change <= tolerance * (1 - gamma) / (2 * max(gamma, 1e-12)):
            break
    init = _initial(mdp, states)
    expected_q = np.where(np.isfinite(q), q, 0.0) @ init  # the first action: greedy in expectation over s0
    first = int(np.argmax(np.where(admissible @ init > 0, expected_q, -np.inf)))
    value = float(init @ v_opt)
    greedy = (
        None
        if table is None
        else Policy(
            mdp.name,
            tuple(mdp.space.names),
            tuple(int(c) for c in mdp.space.cards),
            tuple(mdp.actions),
            table if h is not None else table[0],
            h,
            float(gamma),
            value,
        )
    )
    return Solution(
        value=value,
        first_action=mdp.actions[first],
        random_value=float(init @ v_rand),
        fixed_action=None if fixed is None else mdp.actions[fixed],
        fixed_value=None if fixed is None else float(init @ v_fixed),
        method=method,
        horizon=h,
        discount=gamma,
        iterations=done,
        values=v_opt,
        q=q,
        policy=greedy,
    )
