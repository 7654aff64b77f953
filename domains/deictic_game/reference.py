"""A hand-written numba loop of the deictic game's rules: the benchmarks' reference, not the library's.

``fmdp bench game`` and ``fmdp bench agents`` time it beside fmdp's generated code and print
fmdp/reference, the distance to what a specialized loop reaches.  It restates the rules of
docs/deictic-game.md directly — no tables, no 2-TBN, one uniform per decision rather than one per
node, the xorshift64* state in a register — for the default rules only (``CHASE_MOVES = "free"``,
``OBSTACLES = "benign"``).  Its stream is its own, so it agrees with the declared game in
distribution, not draw for draw: tests/test_reference_game.py checks its next states against the
exact P of eq. 2 (chi-square) and its candidate likelihoods against
:class:`inference.ProjectedLikelihood`.

The agent loop is what ``fmdp bench agents``' "weights every step" row runs: bind each pointer to
its top candidate (the retriever among the others), act ε-greedily on the option state, step the
world, update both pointers' weights by eq. 3 over every candidate (the retriever's through the
delayer's binding, its excluded candidate held), no Q update (IF learns nothing while the
delayer is unknown, and with identification "none" it stays unknown).

numba is used here, and only here in ``domains/``, because this module *is* a hand-written
compiled loop; nothing but the benchmarks imports it (tests/test_architecture.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from .mechanisms import parse_map

__all__ = ["GameRules", "rollout", "agent_steps", "move_probability", "next_state"]

_DX = np.array([0, 0, 1, -1, 0], dtype=np.int64)  # N, S, E, W, stay
_DY = np.array([-1, 1, 0, 0, 0], dtype=np.int64)
WALK, CHASE, HOLD = 0, 1, 2
#: The neighbour (dx + 1, dy + 1) of the agent as a blocked-direction bit (N 1, S 2, E 4, W 8).
_NEAR_BIT = np.array([[0, 8, 0], [1, 0, 2], [0, 4, 0]], dtype=np.int64)
#: Per 4-bit mask of moves: how many, and the k-th move in it.
_COUNT = np.array([bin(m).count("1") for m in range(16)], dtype=np.int64)
_KTH = np.array(
    [[[b for b in range(4) if m >> b & 1][k] if k < bin(m).count("1") else 4 for k in range(4)] for m in range(16)], dtype=np.int64
)


def open_masks(grid: np.ndarray) -> np.ndarray:
    """(w, h) per cell: the 4-bit mask of moves (N, S, E, W) onto a free cell of ``grid`` (h, w)."""
    h, w = grid.shape
    out = np.zeros((w, h), dtype=np.int64)
    for x in range(w):
        for y in range(h):
            for m in range(4):
                nx, ny = x + _DX[m], y + _DY[m]
                if 0 <= nx < w and 0 <= ny < h and grid[ny, nx]:
                    out[x, y] |= 1 << m
    return out


@dataclass(frozen=True, eq=False)
class GameRules:
    """The game's parameters as arrays for the loops (world map, option room, roles, rates)."""

    agent_open: np.ndarray  # (W, H) the agent's open moves per cell (:func:`open_masks` of the map)
    room_open: np.ndarray  # (w, h) the adversaries' open moves per room cell
    option_open: np.ndarray  # (w, h) the option MDP's open moves per room cell (the likelihoods are the option MDP's)
    cells: np.ndarray  # (n, 2) the room's free cells (x, y): the adversaries' initial distribution
    ints: np.ndarray  # delayer, retriever (0-based), adversaries, diamond x, y, exit x, y, door x, y, theft (1 chasing, 0 contact)
    rates: np.ndarray  # slip, chase, hold, option chase, exit reward, empty exit reward
    option_strides: np.ndarray  # (8,) ax, ay, held, has, dx, dy, rx, ry

    @staticmethod
    def of(world) -> GameRules:
        """The rules of a loaded ``deictic_game`` world (default chase and obstacle rules only)."""
        p = world.parameters
        if p["CHASE_MOVES"] != "free" or p["OBSTACLES"] != "benign" or p["THEFT"] not in ("chasing", "contact"):
            raise ValueError("the reference loop knows the default rules only (CHASE_MOVES='free', OBSTACLES='benign')")
        option = world.schemas["fetch"].option_mdp
        n = int(p["N_ADVERSARIES"])
        names = ["ax", "ay", "held", "has", *[f"x{k}" for k in range(1, n + 1)], *[f"y{k}" for k in range(1, n + 1)]]
        assert [v.name for v in world.space.variables] == names and [v.name for v in option.space.variables] == [
            "ax",
            "ay",
            "held",
            "has",
            "dx",
            "dy",
            "rx",
            "ry",
        ]
        game, training = parse_map(p["MAP"]), parse_map(option.parameters["MAP"])
        w, h = game.room_size
        ys, xs = np.nonzero(game.room[:h, :w])
        ints = [
            int(p["DELAYER"]) - 1,
            int(p["RETRIEVER"]) - 1,
            n,
            *game.diamond,
            int(p["EXIT_X"]),
            int(p["EXIT_Y"]),
            int(p["DOOR_X"]),
            int(p["DOOR_Y"]),
            int(p["THEFT"] == "chasing"),
        ]
        rates = [p["SLIP"], p["CHASE"], p["HOLD"], option.parameters["CHASE"], p["EXIT_REWARD"], p["EXIT_REWARD_EMPTY"]]
        return GameRules(
            open_masks(game.agent_free),
            open_masks(game.room[:h, :w]),
            open_masks(training.room[:h, :w]),
            np.stack([xs, ys], axis=1).astype(np.int64),
            np.array(ints, dtype=np.int64),
            np.array(rates, dtype=np.float64),
            np.array(option.space.strides, dtype=np.int64),
        )

    @property
    def arrays(self) -> tuple:
        return (self.agent_open, self.room_open, self.option_open, self.cells, self.ints, self.rates)


_jit = numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")


@_jit
def _uniform(s):  # pragma: no cover - compiled
    """xorshift64*: (new state, a double in [0, 1))."""
    s ^= s >> numba.uint64(12)
    s ^= s << numba.uint64(25)
    s ^= s >> numba.uint64(27)
    return s, ((s * numba.uint64(2685821657736338717)) >> numba.uint64(11)) * (1.0 / 9007199254740992.0)


@_jit
def _reducing(moves, x, y, tx, ty):  # pragma: no cover - compiled
    """The open moves (a 4-bit mask ``moves``) that reduce the distance from (x, y) to (tx, ty)."""
    return moves & ((ty < y) | (ty > y) << 1 | (tx > x) << 2 | (tx < x) << 3)


@_jit
def _bit_count(mask):  # pragma: no cover - compiled
    return (mask & 1) + (mask >> 1 & 1) + (mask >> 2 & 1) + (mask >> 3 & 1)


@_jit
def _adversary(room_open, x, y, mode, tx, ty, chase, s):  # pragma: no cover - compiled
    """One adversary step: (x', y', state). Hold: stay; chase: with probability ``chase`` a uniform
    open reducing move (stay if none), else walk: one of N, S, E, W, stay, a blocked move staying."""
    if mode == HOLD:
        return x, y, s
    s, u = _uniform(s)
    moves = room_open[x, y]
    if mode == CHASE and u < chase:
        reducing = _reducing(moves, x, y, tx, ty)
        n = _COUNT[reducing]
        if n == 0:
            return x, y, s
        m = _KTH[reducing, min(int(u / chase * n), n - 1)]
        return x + _DX[m], y + _DY[m], s
    v = (u - chase) / (1.0 - chase) if mode == CHASE else u
    m = min(int(v * 5), 4)
    go = moves >> m & 1  # 0 for stay (the mask has 4 bits) and for a blocked move: branch-free
    return x + _DX[m] * go, y + _DY[m] * go, s


@_jit
def _world_step(z, action, s, agent_open, room_open, ints, rates):  # pragma: no cover - compiled
    """The next state of ``z`` (ax, ay, held, has, x1..xn, y1..yn) in place; returns the stream state."""
    d, r, n = ints[0], ints[1], ints[2]
    ax, ay, held, has = z[0], z[1], z[2], z[3]
    blocked = 0  # benign adversaries, and the retriever without the diamond, on the agent's neighbours
    for k in range(n):
        ex, ey = z[4 + k] - ax + 1, z[4 + n + k] - ay + 1
        if 0 <= ex <= 2 and 0 <= ey <= 2 and k != d and not (k == r and has):
            blocked |= _NEAR_BIT[ex, ey]
    caught = ax == z[4 + d] and ay == z[4 + n + d]
    nax, nay = ax, ay
    if not held:
        s, u = _uniform(s)
        m = action if u >= rates[0] else min(int(u / rates[0] * 4), 3)
        go = (agent_open[ax, ay] & ~blocked) >> m & 1
        nax, nay = ax + _DX[m] * go, ay + _DY[m] * go
    for k in range(n):
        mode = WALK
        if k == d:
            mode = HOLD if held else CHASE
        elif k == r and has and not caught:
            mode = CHASE
        z[4 + k], z[4 + n + k], s = _adversary(room_open, z[4 + k], z[4 + n + k], mode, ax, ay, rates[1], s)
    if held:
        s, u = _uniform(s)
        z[2] = u < rates[2]
    else:
        z[2] = nax == z[4 + d] and nay == z[4 + n + d]
    chasing = has and not caught  # the retriever's mode this step (a benign one takes nothing, under the paper's rule)
    stolen = nax == z[4 + r] and nay == z[4 + n + r] and (chasing or ints[9] == 0)
    z[3] = (has or (nax == ints[3] and nay == ints[4])) and not stolen
    z[0], z[1] = nax, nay
    return s


@_jit
def _reset(z, s, cells, ints):  # pragma: no cover - compiled
    n = ints[2]
    z[0], z[1], z[2], z[3] = ints[7], ints[8], 0, 0
    for k in range(n):
        s, u = _uniform(s)
        c = min(int(u * len(cells)), len(cells) - 1)
        z[4 + k], z[4 + n + k] = cells[c, 0], cells[c, 1]
    return s


@_jit
def _after_step(z, t, step_limit, s, cells, ints):  # pragma: no cover - compiled
    """After step t of an episode: a new episode at the exit or the step limit. Returns (t, stream state, 1 if one ended)."""
    if t >= step_limit or (z[0] == ints[5] and z[1] == ints[6]):
        return 0, _reset(z, s, cells, ints), 1
    return t, s, 0


@numba.njit(cache=True, nogil=True, error_model="numpy")
def rollout(n_steps, step_limit, rng_state, agent_open, room_open, option_open, cells, ints, rates):  # pragma: no cover - compiled
    """Random actions for ``n_steps`` world steps, resetting at the exit and the step limit (as
    :func:`fmdp.compile.codegen.random_rollout` does); the episodes finished."""
    z = np.zeros(4 + 2 * ints[2], dtype=np.int64)
    s = _reset(z, rng_state[0], cells, ints)
    finished = 0
    t = 0
    for _ in range(n_steps):
        s, u = _uniform(s)
        s = _world_step(z, int(u * 4), s, agent_open, room_open, ints, rates)
        t, s, ended = _after_step(z, t + 1, step_limit, s, cells, ints)
        finished += ended
    rng_state[0] = s
    return finished


@numba.njit(cache=True, nogil=True, error_model="numpy")
def next_state(z, action, rng_state, agent_open, room_open, option_open, cells, ints, rates):  # pragma: no cover - compiled
    """One step of ``z`` in place (for the tests)."""
    rng_state[0] = _world_step(z, action, rng_state[0], agent_open, room_open, ints, rates)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def move_probability(room_open, x, y, nx, ny, mode, tx, ty, chase):  # pragma: no cover - compiled
    """P(an adversary at (x, y) ends at (nx, ny)) under ``mode`` toward (tx, ty), in the room whose
    open moves per cell are ``room_open`` (:func:`open_masks`)."""
    if mode == HOLD:
        return 1.0 if nx == x and ny == y else 0.0
    c = chase if mode == CHASE else 0.0
    moves = room_open[x, y]
    mask = _reducing(moves, x, y, tx, ty) if c > 0.0 else 0
    n = _bit_count(mask)
    if nx == x and ny == y:
        return (1.0 - c) / 5 * (5 - _bit_count(moves)) + (c if n == 0 else 0.0)
    for m in range(4):
        if nx == x + _DX[m] and ny == y + _DY[m] and moves >> m & 1:
            return (1.0 - c) / 5 + (c / n if mask >> m & 1 else 0.0)
    return 0.0


@numba.njit(cache=True, nogil=True, error_model="numpy")
def move_log_table(room_open, chase):  # pragma: no cover - compiled
    """log P(move | x, y, direction code, mode) for every cell, direction (sx, sy), mode and move (N, S, E, W, stay)."""
    w, h = room_open.shape
    out = np.full((w, h, 9, 3, 5), -np.inf)
    for x in range(w):
        for y in range(h):
            for code in range(9):
                tx, ty = x + code // 3 - 1, y + code % 3 - 1
                for mode in range(3):
                    for m in range(5):
                        p = move_probability(room_open, x, y, x + _DX[m], y + _DY[m], mode, tx, ty, chase)
                        if p > 0.0:
                            out[x, y, code, mode, m] = np.log(p)
    return out


@_jit
def _move_of(x, y, nx, ny):  # pragma: no cover - compiled
    """The move (N, S, E, W, stay) from (x, y) to (nx, ny), -1 if it is none."""
    for m in range(5):
        if nx == x + _DX[m] and ny == y + _DY[m]:
            return m
    return -1


@_jit
def _direction(x, y, tx, ty):  # pragma: no cover - compiled
    return (np.sign(tx - x) + 1) * 3 + np.sign(ty - y) + 1


@_jit
def _candidate_log(log_table, x, y, nx, ny, code, mode, log_nu):  # pragma: no cover - compiled
    m = _move_of(x, y, nx, ny)
    return log_nu if m < 0 else max(log_nu, log_table[x, y, code, mode, m])


@_jit
def _normalise(log_w, l, n, held_out):  # pragma: no cover - compiled
    """Renormalise row l over its candidates but ``held_out`` (which keeps its weight): the others keep their mass."""
    top = -np.inf
    for c in range(n):
        if c != held_out:
            top = max(top, log_w[l, c])
    total = 0.0
    for c in range(n):
        if c != held_out:
            total += np.exp(log_w[l, c] - top)
    shift = top + np.log(total)
    if held_out >= 0:
        shift -= np.log1p(-np.exp(log_w[l, held_out]))
    for c in range(n):
        if c != held_out:
            log_w[l, c] -= shift


@numba.njit(cache=True, nogil=True, error_model="numpy")
def candidate_logs(z0, z1, delayer, log_table, log_nu, ints, out):  # pragma: no cover - compiled
    """max(log ν, log P^l_O) of every candidate, delayer (row 0) and retriever given the delayer's
    binding (row 1), for the world transition z0 → z1."""
    n = ints[2]
    ax, ay, held, has = z0[0], z0[1], z0[2], z0[3]
    caught = ax == z0[4 + delayer] and ay == z0[4 + n + delayer]
    dmode = HOLD if held else CHASE
    rmode = CHASE if has and not caught else WALK
    for c in range(n):
        x, y, nx, ny = z0[4 + c], z0[4 + n + c], z1[4 + c], z1[4 + n + c]
        code = _direction(x, y, ax, ay)
        out[0, c] = _candidate_log(log_table, x, y, nx, ny, code, dmode, log_nu)
        out[1, c] = _candidate_log(log_table, x, y, nx, ny, code, rmode, log_nu)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def agent_steps(
    n_steps, step_limit, epsilon, log_nu, q, log_table, rng_state, option_strides, agent_open, room_open, option_open, cells, ints, rates
):  # pragma: no cover - compiled
    """``n_steps`` agent steps with eq. 3 over every candidate of both pointers at every step (module docstring); the episodes finished."""
    n = ints[2]
    z0 = np.zeros(4 + 2 * n, dtype=np.int64)
    z1 = np.zeros(4 + 2 * n, dtype=np.int64)
    log_w = np.full((2, n), -np.log(n))
    evidence = np.zeros((2, n))
    s = _reset(z1, rng_state[0], cells, ints)
    finished = 0
    t = 0
    for _ in range(n_steps):
        d = 0
        for c in range(1, n):
            if log_w[0, c] > log_w[0, d]:
                d = c
        r = 1 if d == 0 else 0
        for c in range(n):
            if c != d and log_w[1, c] > log_w[1, r]:
                r = c
        for j in range(len(z1)):
            z0[j] = z1[j]
        state = (
            z0[0] * option_strides[0]
            + z0[1] * option_strides[1]
            + z0[2] * option_strides[2]
            + z0[3] * option_strides[3]
            + z0[4 + d] * option_strides[4]
            + z0[4 + n + d] * option_strides[5]
            + z0[4 + r] * option_strides[6]
            + z0[4 + n + r] * option_strides[7]
        )
        s, u = _uniform(s)
        s, v = _uniform(s)
        if u < epsilon:
            a = min(int(v * 4), 3)
        else:  # greedy, ties broken uniformly
            best, ties = q[state, 0], 1
            for b in range(1, 4):
                if q[state, b] > best:
                    best, ties = q[state, b], 1
                elif q[state, b] == best:
                    ties += 1
            k = min(int(v * ties), ties - 1)
            a = 0
            for b in range(4):
                if q[state, b] == best:
                    if k == 0:
                        a = b
                        break
                    k -= 1
        s = _world_step(z1, a, s, agent_open, room_open, ints, rates)
        candidate_logs(z0, z1, d, log_table, log_nu, ints, evidence)
        for l in range(2):
            for c in range(n):
                if not (l == 1 and c == d):
                    log_w[l, c] += evidence[l, c]
        _normalise(log_w, 0, n, -1)
        _normalise(log_w, 1, n, d)
        t, s, ended = _after_step(z1, t + 1, step_limit, s, cells, ints)
        finished += ended
    rng_state[0] = s
    return finished
