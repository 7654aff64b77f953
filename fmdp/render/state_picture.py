"""A picture of any factored state: one row per feature, its name and value beside a swatch.

``fmdp render`` draws it for a domain without a picture of its own (a TOML or SPUDD file, an RDDL
problem): the state after ``steps`` random admissible steps from an initial state, all drawn
from one seeded ``numpy.random.Generator``.  A boolean feature's swatch is green when true and
grey when false; a multi-valued one's shade grows with its value's index.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fmdp.model.mdp import StructuredMDP
from fmdp.render.bitmap_font import draw_text, text_width
from fmdp.render.png import write_png

__all__ = ["state_picture", "random_state", "render_state_png"]

ROW, SWATCH, MARGIN, PER_COLUMN, SCALE = 18, 12, 10, 32, 2
BACKGROUND, INK, TRUE, FALSE = (255, 255, 255), (30, 30, 30), (46, 139, 87), (200, 200, 200)


def _swatch_color(states: tuple[str, ...], index: int) -> tuple[int, int, int]:
    if set(states) == {"false", "true"}:
        return TRUE if states[index] == "true" else FALSE
    shade = index / max(len(states) - 1, 1)
    return (int(220 - 170 * shade), int(225 - 120 * shade), int(240 - 60 * shade))


def state_picture(mdp: StructuredMDP, state: np.ndarray, title: str) -> np.ndarray:
    """An (H, W, 3) uint8 image of ``state`` (a value vector of ``mdp``); every state of a domain gets
    the same size for the same title length (a video's frames must)."""
    labels = [f"{v.name} = {v.states[int(x)]}" for v, x in zip(mdp.space, state)]
    widest = [max(text_width(f"{v.name} = {name}", SCALE) for name in v.states) for v in mdp.space]  # the size is the domain's, not the state's
    columns = [labels[i:i + PER_COLUMN] for i in range(0, len(labels), PER_COLUMN)] or [[]]
    width_of = [SWATCH + 6 + max(widest[i:i + PER_COLUMN], default=0) for i in range(0, max(len(labels), 1), PER_COLUMN)]
    width = max(sum(width_of) + MARGIN * (len(columns) + 1), text_width(title, SCALE) + 2 * MARGIN)
    height = MARGIN * 3 + ROW * (1 + max(len(c) for c in columns))
    image = np.full((height, width, 3), BACKGROUND, dtype=np.uint8)
    draw_text(image, MARGIN, MARGIN, title, INK, scale=SCALE)
    x, k = MARGIN, 0
    for col, col_width in zip(columns, width_of):
        for r, text in enumerate(col):
            y = MARGIN * 2 + ROW * (r + 1)
            variable = mdp.space.variables[k]
            image[y:y + SWATCH, x:x + SWATCH] = _swatch_color(variable.states, int(state[k]))
            draw_text(image, x + SWATCH + 6, y + 1, text, INK, scale=SCALE)
            k += 1
        x += col_width + MARGIN
    return image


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
