"""A picture of any factored state: one row per feature, its name and value beside a swatch, and a
grid where the domain declares coordinates.

``fmdp render`` draws it for a domain without a picture of its own (a TOML or SPUDD file, an RDDL
problem): the state after ``steps`` random admissible steps from an initial state, all drawn
from one seeded ``numpy.random.Generator``.  A boolean feature's swatch is green when true and
grey when false; a multi-valued one's shade grows with its value's index.  A domain whose file
declares ``[[picture]]`` markers (``x``, ``y``: two variables; ``label``) also gets a grid under
the rows, one cell per (x, y) value pair, each marker a filled cell at its coordinates.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from PIL import Image, ImageDraw

from fmdp.model.mdp import StructuredMDP
from fmdp.render.png import write_png
from fmdp.render.text import font, text_width

__all__ = ["state_picture", "random_state", "render_state_png"]

ROW, SWATCH, MARGIN, PER_COLUMN, CELL = 18, 12, 10, 32, 28
BACKGROUND, INK, TRUE, FALSE, GRID_LINE = (255, 255, 255), (30, 30, 30), (46, 139, 87), (200, 200, 200), (190, 190, 190)
MARKER_COLORS = (
    (31, 119, 180),
    (214, 39, 40),
    (44, 160, 44),
    (148, 103, 189),
    (255, 127, 14),
    (140, 86, 75),
    (227, 119, 194),
    (23, 190, 207),
)


def _swatch_color(states: tuple[str, ...], index: int) -> tuple[int, int, int]:
    if set(states) == {"false", "true"}:
        return TRUE if states[index] == "true" else FALSE
    shade = index / max(len(states) - 1, 1)
    return (int(220 - 170 * shade), int(225 - 120 * shade), int(240 - 60 * shade))


def state_picture(mdp: StructuredMDP, state: np.ndarray, title: str) -> np.ndarray:
    """An (H, W, 3) uint8 image of ``state`` (a value vector of ``mdp``); every state of a domain gets
    the same size for the same title length (a video's frames must)."""
    labels = [f"{v.name} = {v.states[int(x)]}" for v, x in zip(mdp.space, state)]
    widest = [max(text_width(f"{v.name} = {name}") for name in v.states) for v in mdp.space]  # the size is the domain's, not the state's
    columns = [labels[i : i + PER_COLUMN] for i in range(0, len(labels), PER_COLUMN)] or [[]]
    width_of = [SWATCH + 6 + max(widest[i : i + PER_COLUMN], default=0) for i in range(0, max(len(labels), 1), PER_COLUMN)]
    width = max(sum(width_of) + MARGIN * (len(columns) + 1), text_width(title) + 2 * MARGIN)
    rows_height = MARGIN * 3 + ROW * (1 + max(len(c) for c in columns))
    grid = grid_size(mdp) if mdp.picture else None
    if grid is not None:
        width = max(width, MARGIN * 2 + grid[0] * CELL)
    picture = Image.new("RGB", (width, rows_height + (MARGIN * 2 + grid[1] * CELL if grid else 0)), BACKGROUND)
    draw = ImageDraw.Draw(picture)
    draw.text((MARGIN, MARGIN), title, fill=INK, font=font())
    x, k = MARGIN, 0
    for col, col_width in zip(columns, width_of):
        for r, text in enumerate(col):
            y = MARGIN * 2 + ROW * (r + 1)
            draw.rectangle((x, y, x + SWATCH - 1, y + SWATCH - 1), fill=_swatch_color(mdp.space.variables[k].states, int(state[k])))
            draw.text((x + SWATCH + 6, y - 1), text, fill=INK, font=font())
            k += 1
        x += col_width + MARGIN
    if grid is not None:
        _grid(draw, mdp, state, rows_height + MARGIN, *grid)
    return np.asarray(picture).copy()


def grid_size(mdp: StructuredMDP) -> tuple[int, int]:
    """(columns, rows) of the grid a domain's ``[[picture]]`` markers are drawn on: the largest
    cardinality among their x features, and among their y features."""
    cards = mdp.space.cards
    return max(int(cards[m.x]) for m in mdp.picture), max(int(cards[m.y]) for m in mdp.picture)


def _grid(draw: ImageDraw.ImageDraw, mdp: StructuredMDP, state: np.ndarray, top: int, columns: int, rows: int) -> None:
    """The markers on their grid, under the feature rows: one cell per (x, y) value pair, a marker a
    filled cell with its label (several on one cell: the last drawn, its label first)."""
    left = MARGIN
    for r in range(rows + 1):
        draw.line((left, top + r * CELL, left + columns * CELL, top + r * CELL), fill=GRID_LINE)
    for c in range(columns + 1):
        draw.line((left + c * CELL, top, left + c * CELL, top + rows * CELL), fill=GRID_LINE)
    for k, marker in enumerate(mdp.picture):
        x0, y0 = left + int(state[marker.x]) * CELL + 2, top + int(state[marker.y]) * CELL + 2
        draw.rectangle((x0, y0, x0 + CELL - 4, y0 + CELL - 4), fill=MARKER_COLORS[k % len(MARKER_COLORS)])
        if marker.label:
            draw.text((x0 + (CELL - 3) / 2, y0 + (CELL - 3) / 2), marker.label[:3], fill=BACKGROUND, font=font(), anchor="mm")


def random_state(mdp: StructuredMDP, rng: np.random.Generator, steps: int) -> tuple[np.ndarray, int]:
    """(the state, the steps taken): ``steps`` uniformly drawn admissible actions from an initial
    state, stopping early at a terminal state."""
    state = mdp.sample_initial(rng)
    every = np.arange(len(mdp.actions))
    for step in range(steps):
        if mdp.is_terminal(state):
            return state, step
        allowed = np.flatnonzero(mdp.admissible_batch(np.repeat(state[None], len(every), axis=0), every))
        if not len(allowed):
            return state, step
        state = mdp.sample(state, int(rng.choice(allowed)), rng)
    return state, steps


def render_state_png(mdp: StructuredMDP, out: str | Path, seed: int = 0, steps: int = 20) -> Path:
    """Write the picture of a random state (see :func:`random_state`) to ``out``."""
    state, taken = random_state(mdp, np.random.default_rng(seed), steps)
    return write_png(out, state_picture(mdp, state, f"{mdp.name} after {taken} random steps (seed {seed})"))
