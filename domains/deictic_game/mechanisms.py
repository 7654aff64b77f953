"""Mechanisms of the deictic game (paper §3.3): grid moves read off an ASCII map.

The map (a parameter, ``MAP``) is a block of text, one character a cell, x to the right and y
down, (0, 0) top left:

    ``.`` a free room cell   ``#`` a wall or an obstacle   ``*`` the diamond's cell (in the room)
    ``D`` the door (in the room's wall)   ``c`` a corridor cell   ``E`` the exit (ends the episode)

The agent walks on every cell but ``#``; adversaries only on room cells (``.`` and ``*``), whose
bounding box must start at (0, 0) so that room-relative coordinates are map coordinates.
Moves are N, S, E, W and stay; a move into a cell one may not enter leaves one in place.

Two rules are parameters of the game files (the README's rules section says which is default):

- ``chase_moves``: ``"free"`` — a chasing step is uniform among the distance-reducing moves
  whose target cell is free, and a stay if none is; ``"any"`` — uniform among all
  distance-reducing moves, a blocked one becoming a stay (the rule of fmdp 0.1).
- ``obstacles``: ``"benign"`` — benign adversaries (and the retriever while it is benign) are
  mobile obstacles: the agent's move into a cell one of them holds at time t fails; ``"none"``
  — nobody blocks the agent.  The obstacles reach the agent's CPD through a chain of
  deterministic auxiliary nodes, one ``near`` node per adversary (which neighbour of the agent
  it holds, if it blocks) and one ``blocked`` node per adversary (the directions blocked by the
  adversaries so far, a 4-bit mask), so that no table is joint over the adversaries.

Positions are two features, x then y; a step changes at most one of them, so y' has x' as a
parent (an intra-slice arc) and the pair is drawn exactly:

    P(x', y' | ·) = P(x' | ·) · P(y' | ·, x').

All tables are pure functions of their arguments and are cached.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

import fmdp
from fmdp.errors import did_you_mean
from fmdp.formats.mechanisms import Probability
from fmdp.model.variables import Variable

__all__ = ["GameMap", "parse_map", "MOVES"]

#: The five moves, as (dx, dy): N, S, E, W, stay.
MOVES = ((0, -1), (0, 1), (1, 0), (-1, 0), (0, 0))
ACTION_MOVES = {"N": 0, "S": 1, "E": 2, "W": 3}
ROOM, AGENT_ONLY = set(".*"), set("DcE")
LEGEND = ROOM | AGENT_ONLY | {"#"}
#: The chase rules and obstacle rules (module docstring).
CHASE_RULES = ("free", "any")
OBSTACLE_RULES = ("benign", "none")
#: States of a ``near`` node: the agent's neighbour an adversary blocks.
NEAR = ("none", "N", "S", "E", "W")
#: States of a ``blocked`` node: a mask of blocked directions, bit m for move m (N 1, S 2, E 4, W 8).
BLOCKED = tuple("".join(d for m, d in enumerate("NSEW") if mask >> m & 1) or "none" for mask in range(16))


@dataclass(frozen=True, eq=False)
class GameMap:
    """A parsed map: which cells the agent and the adversaries may occupy, and the landmarks."""

    text: str
    grid: np.ndarray  # (H, W) characters
    agent_free: np.ndarray  # (H, W) bool
    room: np.ndarray  # (H, W) bool: the adversaries' cells
    diamond: tuple[int, int]
    door: tuple[int, int]
    exit: tuple[int, int]

    @property
    def width(self) -> int:
        return self.grid.shape[1]

    @property
    def height(self) -> int:
        return self.grid.shape[0]

    @property
    def room_size(self) -> tuple[int, int]:
        """(width, height) of the room's bounding box (it starts at (0, 0))."""
        ys, xs = np.nonzero(self.room)
        return int(xs.max()) + 1, int(ys.max()) + 1


@functools.lru_cache(maxsize=16)
def parse_map(text: str) -> GameMap:
    """Parse and check a map; a DomainError names what is wrong."""
    rows = [r for r in text.strip("\n").split("\n")]
    if not rows or len({len(r) for r in rows}) != 1:
        raise fmdp.DomainError(
            "MAP", "a rectangle of characters (all rows the same length)", f"row lengths {sorted({len(r) for r in rows})}"
        )
    grid = np.array([list(r) for r in rows])
    bad = sorted(set(grid.reshape(-1)) - LEGEND)
    if bad:
        raise fmdp.DomainError("MAP", f"only the characters {''.join(sorted(LEGEND))}", repr("".join(bad)))

    def single(ch: str, name: str) -> tuple[int, int]:
        ys, xs = np.nonzero(grid == ch)
        if len(xs) != 1:
            raise fmdp.DomainError("MAP", f"exactly one {name} {ch!r}", str(len(xs)))
        return int(xs[0]), int(ys[0])

    game_map = GameMap(
        text=text,
        grid=grid,
        agent_free=grid != "#",
        room=np.isin(grid, list(ROOM)),
        diamond=single("*", "diamond"),
        door=single("D", "door"),
        exit=single("E", "exit"),
    )
    ys, xs = np.nonzero(game_map.room)
    w, h = game_map.room_size
    if xs.min() != 0 or ys.min() != 0 or (game_map.grid[:h, :w] != "#").sum() != game_map.room.sum():
        raise fmdp.DomainError("MAP", "room cells in a block at the top left, with no agent-only cell inside it", "room cells elsewhere")
    return game_map


def _check_card(var: Variable, expected: int, what: str) -> None:
    if var.card != expected:
        raise fmdp.DomainError(var.name, f"{expected} states for {what} (from the map)", str(var.card))


def _coordinates(xcard: int, ycard: int) -> tuple[np.ndarray, np.ndarray]:
    """(x, y) of every row of a table over parents (x, y) in C order."""
    x, y = np.meshgrid(np.arange(xcard), np.arange(ycard), indexing="ij")
    return x.reshape(-1), y.reshape(-1)


def _open_moves(x: np.ndarray, y: np.ndarray, free: np.ndarray) -> np.ndarray:
    """(rows, 4) bool: may one at (x, y) move N, S, E, W onto a free cell of the map?"""
    h, w = free.shape
    out = np.zeros((len(x), 4), dtype=bool)
    for m, (dx, dy) in enumerate(MOVES[:4]):
        nx, ny = x + dx, y + dy
        inside = (nx >= 0) & (nx < w) & (ny >= 0) & (ny < h)
        out[:, m] = inside & free[np.clip(ny, 0, h - 1), np.clip(nx, 0, w - 1)]
    return out


def _effective(move_probs: np.ndarray, open_moves: np.ndarray) -> np.ndarray:
    """(rows, 5) probabilities of each *effective* move: a move that is not open becomes stay."""
    out = move_probs.copy()
    out[:, 4] += np.where(open_moves, 0.0, out[:, :4]).sum(axis=1)
    out[:, :4] = np.where(open_moves, out[:, :4], 0.0)
    return out


def _x_table(effective: np.ndarray, x: np.ndarray, xcard: int) -> np.ndarray:
    """(rows, xcard): P(x' | row) from effective move probabilities."""
    table = np.zeros((len(x), xcard))
    rows = np.arange(len(x))
    for m, (dx, _) in enumerate(MOVES):
        np.add.at(table, (rows, np.clip(x + dx, 0, xcard - 1)), effective[:, m])
    return table


def _y_table(effective: np.ndarray, x: np.ndarray, y: np.ndarray, xcard: int, ycard: int) -> np.ndarray:
    """(rows, xcard, ycard): P(y' | row, x'). A step changes x or y, never both."""
    table = np.zeros((len(x), xcard, ycard))
    rows = np.arange(len(x))
    table[rows, :, y] = 1.0  # x' != x: y stays (and any impossible x' gets this valid row)
    stay_x = effective[:, 0] + effective[:, 1] + effective[:, 4]  # N, S and stay keep x
    given = np.zeros((len(x), ycard))
    for m in (0, 1, 4):
        np.add.at(given, (rows, np.clip(y + MOVES[m][1], 0, ycard - 1)), effective[:, m])
    possible = stay_x > 0
    table[rows[possible], x[possible]] = given[possible] / stay_x[possible, None]
    return table


def _move_probabilities(
    rows: int,
    *,
    chase: float = 0.0,
    direction: np.ndarray | None = None,
    open_moves: np.ndarray | None = None,
    intended: int | None = None,
    slip: float = 0.0,
) -> np.ndarray:
    """(rows, 5) intended-move distributions before walls.

    A walker picks each of the 5 moves with probability 1/5; a chaser, with probability ``chase``,
    one of the moves that reduce its distance to the target in ``direction`` (sx, sy per row),
    uniformly — among those that are ``open_moves`` when given (the "free" rule), a stay if none
    is — and walks otherwise; the agent takes its ``intended`` move, which a uniformly random one
    of N, S, E, W replaces with probability ``slip``.
    """
    if intended is not None:
        probs = np.zeros((rows, 5))
        probs[:, :4] = slip / 4
        probs[:, intended] += 1 - slip
        return probs
    probs = np.full((rows, 5), (1 - chase) / 5)
    if chase and direction is not None:
        sx, sy = direction[:, 0], direction[:, 1]
        reducing = np.stack([sy < 0, sy > 0, sx > 0, sx < 0], axis=1)
        if open_moves is not None:
            reducing &= open_moves
        reducing = reducing.astype(float)
        n = reducing.sum(axis=1, keepdims=True)
        probs[:, :4] += chase * np.divide(reducing, n, out=np.zeros_like(reducing), where=n > 0)
        probs[:, 4] += chase * (n[:, 0] == 0)
    return probs


def _check_rule(value: str, rules: tuple[str, ...], name: str) -> None:
    if value not in rules:
        raise fmdp.DomainError(name, f"one of {list(rules)}", repr(value), did_you_mean(str(value), rules))


# --- directions and modes (auxiliary nodes) -------------------------------------------------------
DIRECTIONS = tuple(f"{sx},{sy}" for sx in (-1, 0, 1) for sy in (-1, 0, 1))


@functools.lru_cache(maxsize=64)
def _direction_table(cards: tuple[int, int, int, int]) -> np.ndarray:
    x, y, tx, ty = (a.reshape(-1) for a in np.indices(cards))
    code = (np.sign(tx - x) + 1) * 3 + (np.sign(ty - y) + 1)
    return np.eye(9)[code].reshape(*cards, 9)


@fmdp.mechanism("direction")
def direction(child: Variable, parents: Sequence[Variable]) -> np.ndarray:
    """Auxiliary: the signs (sx, sy) of target − self, parents (x, y, target x, target y)."""
    if child.states != DIRECTIONS or len(parents) != 4:
        raise fmdp.DomainError(
            "direction",
            f"a child with states {list(DIRECTIONS)} and parents (x, y, tx, ty)",
            f"{list(child.states)} with {len(parents)} parents",
        )
    return _direction_table(tuple(p.card for p in parents))


@functools.lru_cache(maxsize=64)
def _same_cell_table(cards: tuple[int, int, int, int]) -> np.ndarray:
    x1, y1, x2, y2 = np.indices(cards)
    same = (x1 == x2) & (y1 == y2)
    return np.stack([~same, same], axis=-1).astype(float)


@fmdp.mechanism("same_cell")
def same_cell(child: Variable, parents: Sequence[Variable]) -> np.ndarray:
    """Auxiliary {no, yes}: are (x1, y1) and (x2, y2) the same cell? Parents x1, y1, x2, y2."""
    if child.states != ("no", "yes") or len(parents) != 4:
        raise fmdp.DomainError(
            "same_cell", "a child with states [no, yes] and parents (x1, y1, x2, y2)", f"{list(child.states)} with {len(parents)} parents"
        )
    return _same_cell_table(tuple(p.card for p in parents))


# --- adversaries ----------------------------------------------------------------------------------
MODES = ("walk", "chase", "hold")
#: Who takes the diamond back (``theft``): "chasing", the paper's rule (§3.3: the retriever is
#: benign again while the delayer holds the agent, and a benign retriever takes nothing), or
#: "contact" (the retriever's cell takes it whatever its mode: fmdp's rule before 2026-12-22).
THEFTS = ("chasing", "contact")
#: The kinds of adversary a mode node may declare, and the parents each reads.
KINDS = {"delayer": "(held)", "retriever": "(has, caught)", "benign": "(any)"}


@fmdp.mechanism("theft")
def theft(child: Variable, parents: Sequence[Variable], rule: str) -> np.ndarray:
    """Auxiliary {no, yes}: does the retriever take the diamond back? Parents (ax', ay', rx', ry',
    rmode): the agent ends its step on the retriever's cell, and — under the paper's rule
    "chasing" — the retriever was chasing (``rmode``; a benign retriever takes nothing); under
    "contact", whatever its mode."""
    _check_rule(rule, THEFTS, "rule")
    if child.states != ("no", "yes") or len(parents) != 5 or parents[4].states != MODES:
        raise fmdp.DomainError(
            "theft",
            f"a child with states [no, yes] and parents (x1, y1, x2, y2, a mode {list(MODES)})",
            f"{list(child.states)} with parents {[p.name for p in parents]}",
        )
    table = np.repeat(_same_cell_table(tuple(p.card for p in parents[:4]))[..., None, :], len(MODES), axis=-2)
    if rule == "chasing":
        table[..., [0, 2], :] = (1.0, 0.0)  # walking (benign) or holding: no theft
    return table


@fmdp.mechanism("mode")
def mode(child: Variable, parents: Sequence[Variable], kind: str) -> np.ndarray:
    """Auxiliary: an adversary's mode (walk, chase, hold) by ``kind``.

    - "delayer", parents (held,): chase, or hold while the agent is held;
    - "retriever", parents (has, caught): chase while the agent has the diamond and is not on the
      delayer's cell, else walk (benign);
    - "benign", any parents: always walk (a reference model's "benign walk").
    """
    _check_rule(kind, tuple(KINDS), "kind")
    if child.states != MODES:
        raise fmdp.DomainError("mode", f"a child with states {list(MODES)}", str(list(child.states)))
    shape = tuple(p.card for p in parents)
    table = np.zeros((*shape, 3))
    if kind == "benign":
        table[..., 0] = 1.0
        return table
    expected = 1 if kind == "delayer" else 2
    if len(parents) != expected or any(p.states != ("no", "yes") for p in parents):
        raise fmdp.DomainError("parents", f"{KINDS[kind]}, each a no/yes feature, for kind {kind!r}", f"{[p.name for p in parents]}")
    if kind == "delayer":
        table[0, 1] = table[1, 2] = 1.0
    else:
        table[..., 0] = 1.0
        table[1, 0] = (0.0, 1.0, 0.0)
    return table


def _decode_direction(codes: np.ndarray) -> np.ndarray:
    return np.stack([codes // 3 - 1, codes % 3 - 1], axis=1)


@functools.lru_cache(maxsize=64)
def _adversary_tables(map_text: str, chase: float, with_mode: bool, chase_moves: str) -> tuple[np.ndarray, np.ndarray]:
    game_map = parse_map(map_text)
    w, h = game_map.room_size
    room = game_map.room[:h, :w]
    x, y = _coordinates(w, h)
    if not with_mode:
        eff = _effective(_move_probabilities(len(x)), _open_moves(x, y, room))
        xt, yt = _x_table(eff, x, w), _y_table(eff, x, y, w, h)
        return xt.reshape(w, h, w), yt.reshape(w, h, w, h)
    # rows over (x, y, direction, mode)
    xs = np.repeat(x, 9 * 3)
    ys = np.repeat(y, 9 * 3)
    codes = np.tile(np.repeat(np.arange(9), 3), len(x))
    modes = np.tile(np.arange(3), len(x) * 9)
    open_moves = _open_moves(xs, ys, room)
    probs = np.where(
        (modes == 1)[:, None],
        _move_probabilities(
            len(xs), chase=chase, direction=_decode_direction(codes), open_moves=open_moves if chase_moves == "free" else None
        ),
        _move_probabilities(len(xs)),
    )
    probs[modes == 2] = np.eye(5)[4]  # holding the agent: stay
    eff = _effective(probs, open_moves)
    xt, yt = _x_table(eff, xs, w), _y_table(eff, xs, ys, w, h)
    return xt.reshape(w, h, 9, 3, w), yt.reshape(w, h, 9, 3, w, h)


def _adversary_parents(parents: Sequence[Variable], game_map: GameMap, with_x: bool) -> bool:
    """Check the parents (x, y[, direction, mode][, x']) and say whether direction and mode are there."""
    w, h = game_map.room_size
    n = len(parents) - (1 if with_x else 0)
    if n not in (2, 4):
        raise fmdp.DomainError("parents", "(x, y), or (x, y, direction, mode), then x' for y'", f"{len(parents)} parents")
    _check_card(parents[0], w, "the room's x")
    _check_card(parents[1], h, "the room's y")
    if n == 4 and (parents[2].states != DIRECTIONS or parents[3].states != MODES):
        raise fmdp.DomainError(
            "parents", f"a direction {list(DIRECTIONS)} and a mode {list(MODES)}", f"{list(parents[2].states)}, {list(parents[3].states)}"
        )
    return n == 4


def _adversary(child: Variable, parents: Sequence[Variable], map: str, chase: float, chase_moves: str, axis: int) -> np.ndarray:
    game_map = parse_map(map)
    _check_rule(chase_moves, CHASE_RULES, "chase_moves")
    with_mode = _adversary_parents(parents, game_map, with_x=axis == 1)
    _check_card(child, game_map.room_size[axis], "the room's " + "xy"[axis])
    return _adversary_tables(map, float(chase), with_mode, chase_moves)[axis]


@fmdp.mechanism("adversary_x")
def adversary_x(child: Variable, parents: Sequence[Variable], map: str, chase: Probability = 0.0, chase_moves: str = "free") -> np.ndarray:
    """P(x' | x, y[, direction, mode]) of an adversary: walk, chase with probability ``chase``
    (among the moves ``chase_moves`` allows, module docstring), or hold."""
    return _adversary(child, parents, map, chase, chase_moves, axis=0)


@fmdp.mechanism("adversary_y")
def adversary_y(child: Variable, parents: Sequence[Variable], map: str, chase: Probability = 0.0, chase_moves: str = "free") -> np.ndarray:
    """P(y' | x, y[, direction, mode], x') of an adversary (see :func:`adversary_x`)."""
    return _adversary(child, parents, map, chase, chase_moves, axis=1)


# --- mobile obstacles (auxiliary nodes) ------------------------------------------------------------
@functools.lru_cache(maxsize=64)
def _near_table(cards: tuple[int, int, int, int]) -> np.ndarray:
    ax, ay, x, y = (a.reshape(-1) for a in np.indices(cards))
    code = np.zeros(len(ax), dtype=np.int64)  # none
    for m, (dx, dy) in enumerate(MOVES[:4]):
        code[(x == ax + dx) & (y == ay + dy)] = m + 1
    return np.eye(len(NEAR))[code].reshape(*cards, len(NEAR))


@fmdp.mechanism("near")
def near(child: Variable, parents: Sequence[Variable], obstacles: str) -> np.ndarray:
    """Auxiliary: the neighbour (N, S, E, W) of the agent an adversary blocks, or none.

    Parents (ax, ay, x, y) of the agent and the adversary, optionally followed by a {no, yes}
    feature while which the adversary does *not* block (the retriever blocks only while the
    agent has no diamond, i.e. while it is benign).  ``obstacles`` "benign" blocks, "none" never.
    """
    _check_rule(obstacles, OBSTACLE_RULES, "obstacles")
    if child.states != NEAR or len(parents) not in (4, 5) or (len(parents) == 5 and parents[4].states != ("no", "yes")):
        raise fmdp.DomainError(
            "near",
            f"a child with states {list(NEAR)} and parents (ax, ay, x, y[, a no/yes feature])",
            f"{list(child.states)} with {len(parents)} parents",
        )
    table = _near_table(tuple(p.card for p in parents[:4]))
    if obstacles == "none":
        table = np.broadcast_to(np.eye(len(NEAR))[0], table.shape)
    if len(parents) == 5:
        unblocked = np.broadcast_to(np.eye(len(NEAR))[0], table.shape)
        table = np.stack([table, unblocked], axis=-2)
    return np.array(table)


@fmdp.mechanism("blocked")
def blocked(child: Variable, parents: Sequence[Variable]) -> np.ndarray:
    """Auxiliary: the mask of the agent's blocked directions, from (near,) or (blocked, near)."""
    if child.states != BLOCKED or not (
        (len(parents) == 1 and parents[0].states == NEAR)
        or (len(parents) == 2 and parents[0].states == BLOCKED and parents[1].states == NEAR)
    ):
        raise fmdp.DomainError(
            "blocked",
            f"a child with states {list(BLOCKED)} and parents (near) or (blocked, near)",
            f"{len(child.states)} states with {len(parents)} parents",
        )
    bit = np.array([0, 1, 2, 4, 8])  # per NEAR state
    before = np.arange(16)[:, None] if len(parents) == 2 else np.zeros((1, 1), dtype=np.int64)
    mask = before | bit[None, :]
    table = np.eye(16)[mask]
    return table if len(parents) == 2 else table[0]


# --- the agent -------------------------------------------------------------------------------------
@functools.lru_cache(maxsize=64)
def _agent_tables(map_text: str, action: str, slip: float, with_blocked: bool) -> tuple[np.ndarray, np.ndarray]:
    """Tables over rows (x, y, held[, blocked mask]); a move blocked by the mask stays."""
    game_map = parse_map(map_text)
    w, h = game_map.width, game_map.height
    masks = 16 if with_blocked else 1
    x, y = _coordinates(w, h)
    xs, ys = np.repeat(x, 2 * masks), np.repeat(y, 2 * masks)
    held = np.tile(np.repeat(np.arange(2), masks), len(x))
    mask = np.tile(np.arange(masks), 2 * len(x))
    probs = _move_probabilities(len(xs), intended=ACTION_MOVES[action], slip=slip)
    probs[held == 1] = np.eye(5)[4]  # held: the action has no effect
    open_moves = _open_moves(xs, ys, game_map.agent_free) & ((mask[:, None] >> np.arange(4)[None, :]) & 1 == 0)
    eff = _effective(probs, open_moves)
    shape = (w, h, 2, masks) if with_blocked else (w, h, 2)
    return _x_table(eff, xs, w).reshape(*shape, w), _y_table(eff, xs, ys, w, h).reshape(*shape, w, h)


def _agent_checks(child: Variable, parents: Sequence[Variable], game_map: GameMap, action: str, axis: int) -> bool:
    """Check the parents (ax, ay, held[, blocked][, ax']) and say whether a blocked mask is there."""
    if action not in ACTION_MOVES:
        raise fmdp.DomainError("action", f"one of {list(ACTION_MOVES)}", repr(action))
    n = len(parents) - axis
    with_blocked = n == 4 and parents[3].states == BLOCKED
    if n not in (3, 4) or (n == 4 and not with_blocked):
        raise fmdp.DomainError("parents", "(ax, ay, held[, a blocked mask])" + (", ax'" if axis else ""), f"{len(parents)} parents")
    _check_card(parents[0], game_map.width, "the map's x")
    _check_card(parents[1], game_map.height, "the map's y")
    _check_card(child, (game_map.width, game_map.height)[axis], "the agent's coordinate")
    return with_blocked


def _agent(child: Variable, parents: Sequence[Variable], map: str, action: str, slip: float, axis: int) -> np.ndarray:
    game_map = parse_map(map)
    with_blocked = _agent_checks(child, parents, game_map, action, axis)
    return _agent_tables(map, action, float(slip), with_blocked)[axis]


@fmdp.mechanism("agent_x")
def agent_x(child: Variable, parents: Sequence[Variable], map: str, action: str, slip: Probability) -> np.ndarray:
    """P(ax' | ax, ay, held[, blocked]) under ``action``: slips with probability ``slip``; no move
    while held; a move into a wall, or in a direction the ``blocked`` mask holds, stays."""
    return _agent(child, parents, map, action, slip, axis=0)


@fmdp.mechanism("agent_y")
def agent_y(child: Variable, parents: Sequence[Variable], map: str, action: str, slip: Probability) -> np.ndarray:
    """P(ay' | ax, ay, held[, blocked], ax') under ``action`` (see :func:`agent_x`)."""
    return _agent(child, parents, map, action, slip, axis=1)


# --- hold and diamond --------------------------------------------------------------------------------
@fmdp.mechanism("hold")
def hold(child: Variable, parents: Sequence[Variable], p: Probability) -> np.ndarray:
    """P(held' | held, meet): a hold persists with probability ``p`` (a geometric duration);
    a free agent is caught when it ends the step on the delayer's cell (``meet``)."""
    table = np.zeros((2, 2, 2))
    table[0, 0] = (1, 0)
    table[0, 1] = (0, 1)
    table[1, :] = (1 - p, p)
    return table


@fmdp.mechanism("diamond")
def diamond(child: Variable, parents: Sequence[Variable], map: str) -> np.ndarray:
    """P(has' | has, ax', ay', stolen'): the agent has the diamond after the step if it had it or
    stands on the diamond's cell, unless the retriever shares its cell (then it goes back)."""
    game_map = parse_map(map)
    w, h = game_map.width, game_map.height
    has, x, y, stolen = np.indices((2, w, h, 2))
    on_diamond = (x == game_map.diamond[0]) & (y == game_map.diamond[1])
    keeps = ((has == 1) | on_diamond) & (stolen == 0)
    return np.stack([~keeps, keeps], axis=-1).astype(float)


@fmdp.mechanism("room_cells")
def room_cells(child: Variable, parents: Sequence[Variable], map: str) -> np.ndarray:
    """Initial joint P(x, y): uniform over the free room cells (parents (x,), child y)."""
    game_map = parse_map(map)
    w, h = game_map.room_size
    free = game_map.room[:h, :w].T.astype(float)  # (x, y)
    return free / free.sum()
