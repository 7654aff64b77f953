"""The deictic game as a Gymnasium environment, simulated from its compiled 2-TBNs.

``gymnasium.make("fmdp/DeicticGame-v0")`` (registered when ``domains`` is imported; ``make_vec``
gives the native vector environment).  The observation is the factored world state as a
``MultiDiscrete`` (the features of ``domains/deictic_game/domain.toml`` in order: ax, ay, held,
has, x1..xN, y1..yN); actions are N, S, E, W.  ``reset(seed=...)`` seeds the environment's one
``numpy.random.Generator``.

Roles: every ``ROLE_BLOCK`` episodes the delayer and the retriever are redrawn uniformly (two
distinct adversaries).  The world is compiled once, with the delayer as adversary 1 and the
retriever as adversary 2, and the environment relabels adversaries so that adversary i of the
observation is the canonical adversary ``order[i]``: that is exactly the world declared with
``DELAYER`` and ``RETRIEVER`` set to the drawn roles (a relabelling; ``tests/test_deictic_game.py``
checks the probabilities agree), without recompiling it every block.  The draw and the relabelling
are the compiled step's hidden roles (:class:`fmdp.env.kernel.Objects`), so the single and the
vector environment step alike.  The roles appear in ``info`` only when the environment is made with
``debug=True``.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np

import fmdp
from fmdp.env.environment import FactoredMDPEnv, warn_no_render_mode
from fmdp.env.kernel import Objects
from fmdp.env.vector import FactoredMDPVectorEnv
from fmdp.render.text import font, text_width

from . import ENV_ID
from .mechanisms import parse_map

__all__ = ["DeicticGameEnv", "DeicticGameVectorEnv", "ENV_ID", "role_permutation", "game_world"]


def role_permutation(n: int, delayer: int, retriever: int) -> np.ndarray:
    """``order[i]`` = the canonical adversary (0-based; 0 delays, 1 retrieves) shown as adversary i."""
    order = np.empty(n, dtype=np.int64)
    order[delayer] = 0
    order[retriever] = 1
    order[[i for i in range(n) if i not in (delayer, retriever)]] = np.arange(2, n)
    return order


def game_world(parameters: dict) -> tuple[fmdp.StructuredMDP, Objects, int]:
    """The canonical world (delayer 1, retriever 2), its adversaries as objects with two hidden roles
    redrawn every ``ROLE_BLOCK`` episodes, and the step limit.  Worlds are immutable, so one is built
    per choice of parameters and shared (a ``SyncVectorEnv`` of thousands of copies builds it once)."""
    try:
        return _game_world(tuple(sorted(parameters.items())))
    except TypeError:  # an unhashable parameter value: build it anew
        return _build_game_world(parameters)


@functools.lru_cache(maxsize=16)
def _game_world(parameters: tuple) -> tuple[fmdp.StructuredMDP, Objects, int]:
    return _build_game_world(dict(parameters))


def _build_game_world(parameters: dict) -> tuple[fmdp.StructuredMDP, Objects, int]:
    world = fmdp.make("deictic_game", **{**parameters, "DELAYER": 1, "RETRIEVER": 2})
    p, names = world.parameters, world.space.names
    columns = np.array([[names.index(f"x{k}"), names.index(f"y{k}")] for k in range(1, int(p["N_ADVERSARIES"]) + 1)], dtype=np.int64)
    return world, Objects(columns, 2, int(p["ROLE_BLOCK"])), int(p["STEP_LIMIT"])


class DeicticGameEnv(FactoredMDPEnv):
    """The game world of the deictic game (paper §3.3, §4; its rules in the README)."""

    metadata = {"render_modes": ["ansi", "rgb_array"], "render_fps": 8}

    def __init__(self, render_mode: str | None = None, debug: bool = False, **parameters: Any) -> None:
        world, objects, step_limit = game_world(parameters)
        super().__init__(world, render_mode=render_mode, horizon=step_limit, objects=objects)
        self.world, self.debug, self.step_limit = world, debug, step_limit
        p = world.parameters
        self.n_adversaries = int(p["N_ADVERSARIES"])
        self.role_block = int(p["ROLE_BLOCK"])
        self.map = parse_map(p["MAP"])
        self._x, self._y = objects.columns[:, 0], objects.columns[:, 1]

    # --- roles ----------------------------------------------------------------------------------
    @property
    def roles(self) -> dict[str, int]:
        """The current delayer and retriever as 1-based adversary indices of the observation."""
        order = self._copies.order[0]
        return {"delayer": int(np.flatnonzero(order == 0)[0]) + 1, "retriever": int(np.flatnonzero(order == 1)[0]) + 1}

    def observe(self, canonical: np.ndarray) -> np.ndarray:
        """The observation of a canonical state: adversary i shows canonical adversary order[i]."""
        order = self._copies.order[0]
        obs = np.array(canonical, dtype=np.int64)
        obs[self._x] = canonical[self._x[order]]
        obs[self._y] = canonical[self._y[order]]
        return obs

    def _info(self) -> dict[str, Any]:
        info = super()._info()
        return {**info, "roles": self.roles} if self.debug else info

    # --- rendering ------------------------------------------------------------------------------------
    def render(self):
        if self.render_mode == "ansi":
            return self.ansi()
        if self.render_mode == "rgb_array":
            return self.rgb_array()
        warn_no_render_mode(f'gymnasium.make("{ENV_ID}", render_mode="rgb_array")')
        return None

    def _positions(self) -> tuple[tuple[int, int], list[tuple[int, int]], bool, bool]:
        obs = self._engine.obs[0]
        names = self.world.space.names
        agent = (int(obs[names.index("ax")]), int(obs[names.index("ay")]))
        adversaries = [(int(obs[self._x[i]]), int(obs[self._y[i]])) for i in range(self.n_adversaries)]
        return agent, adversaries, bool(obs[names.index("has")]), bool(obs[names.index("held")])

    def ansi(self) -> str:
        """The map with the agent (A, or @ when held), adversaries (1-8) and the diamond (*)."""
        grid = self.map.grid.copy()
        grid[grid == "*"] = "."
        agent, adversaries, has, held = self._positions()
        if not has:
            grid[self.map.diamond[1], self.map.diamond[0]] = "*"
        for i, (x, y) in enumerate(adversaries):
            grid[y, x] = str(i + 1) if i < 9 else "+"
        grid[agent[1], agent[0]] = "@" if held else "A"
        roles = self.roles
        legend = f"t={self.elapsed_steps} has={'yes' if has else 'no'} held={'yes' if held else 'no'}"
        if self.debug:
            legend += f" delayer={roles['delayer']} retriever={roles['retriever']}"
        return "\n".join("".join(row) for row in grid) + "\n" + legend + "\n"

    def rgb_array(self, cell: int = 24, legend: bool = True) -> np.ndarray:
        """An image: walls dark, room white, door tan, corridor grey, exit green; the agent green
        (red when held), the diamond blue; every adversary the same grey — the roles are hidden,
        as in the observation. With ``debug=True`` the delayer is drawn black and the retriever
        white (paper Fig. 1). ``legend`` adds a strip under the map naming each mark."""
        from PIL import Image, ImageDraw

        h, w = self.map.grid.shape
        entries = ["agent", "held agent", "diamond", "adversary"] + (["delayer", "retriever"] if self.debug else [])
        rows = _legend_rows(entries, w * cell, cell) if legend else []
        picture = Image.new("RGB", (w * cell, (h + len(rows)) * cell), LEGEND_BACKGROUND)
        draw = ImageDraw.Draw(picture)
        for y in range(h):
            for x in range(w):
                draw.rectangle((x * cell, y * cell, (x + 1) * cell - 1, (y + 1) * cell - 1), fill=TILE_COLOURS[self.map.grid[y, x]])
        agent, adversaries, has, held = self._positions()
        if not has:
            _disc(draw, cell, *self.map.diamond, "diamond")
        roles = self.roles if self.debug else {"delayer": 0, "retriever": 0}
        for i, (x, y) in enumerate(adversaries):
            _disc(draw, cell, x, y, "delayer" if i + 1 == roles["delayer"] else "retriever" if i + 1 == roles["retriever"] else "adversary")
        _disc(draw, cell, *agent, "held agent" if held else "agent")
        for r, row in enumerate(rows):
            x = 0
            for name, slot in row:
                _disc(draw, cell, 0, h + r, name, left=x)
                draw.text((x + cell + 2, (h + r) * cell + cell / 2), name, fill=LEGEND_TEXT, font=font(), anchor="lm")
                x += slot
        return np.asarray(picture).copy()


TILE_COLOURS = {
    "#": (60, 60, 60),
    ".": (250, 250, 250),
    "*": (250, 250, 250),
    "D": (200, 170, 120),
    "c": (215, 215, 215),
    "E": (150, 220, 150),
}
MARKS = {
    "agent": (30, 170, 60),
    "held agent": (220, 40, 40),
    "diamond": (40, 90, 230),
    "adversary": (150, 150, 150),
    "delayer": (0, 0, 0),
    "retriever": (255, 255, 255),
}
LEGEND_BACKGROUND = (235, 235, 235)
LEGEND_TEXT = (40, 40, 40)


def _disc(draw, cell: int, x: int, y: int, mark: str, left: int | None = None) -> None:
    """The disc of ``mark`` in grid cell (x, y) (or at pixel column ``left`` of row y), the small
    radius for the agent and the diamond; the white retriever outlined in black."""
    radius = (0.3 if "agent" in mark or mark == "diamond" else 0.42) * cell
    cx, cy = (x * cell if left is None else left) + cell / 2, y * cell + cell / 2
    draw.ellipse(
        (cx - radius, cy - radius, cx + radius, cy + radius), fill=MARKS[mark], outline=(0, 0, 0) if mark == "retriever" else None, width=2
    )


def _legend_rows(entries: list[str], width: int, cell: int) -> list[list[tuple[str, int]]]:
    """The legend's (mark, slot width) pairs, as many to a row as fit in ``width``."""
    rows: list[list[tuple[str, int]]] = [[]]
    for name in entries:
        slot = cell + 4 + text_width(name) + cell // 2
        if rows[-1] and sum(s for _, s in rows[-1]) + slot > width:
            rows.append([])
        rows[-1].append((name, slot))
    return rows


class DeicticGameVectorEnv(FactoredMDPVectorEnv):
    """N copies of the game world stepped in one compiled call (``gymnasium.make_vec(ENV_ID, num_envs=N)``):
    copy i is the single environment seeded with ``seed + i``, transition for transition."""

    def __init__(self, num_envs: int, max_episode_steps: int | None = None, **parameters: Any) -> None:
        world, objects, step_limit = game_world(parameters)
        super().__init__(num_envs, world, horizon=step_limit, max_episode_steps=max_episode_steps, objects=objects)


def render_png(out: str, seed: int = 0, steps: int = 20) -> str:
    """``fmdp render deictic_game``: a picture of the state after ``steps`` random steps."""
    from fmdp.render.png import write_png

    env = DeicticGameEnv(render_mode="rgb_array")
    env.reset(seed=seed)
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset()
    return str(write_png(out, env.render()))
