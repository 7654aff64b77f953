"""A 3×5 pixel font for labels in pictures (legends), so that pictures need no imaging library.

Capital letters, digits, space and a few signs; anything else is drawn as a blank. Each glyph is
five rows of three pixels, ``#`` on.
"""

from __future__ import annotations

import numpy as np

__all__ = ["draw_text", "text_width"]

GLYPHS = {
    "A": (".#.", "#.#", "###", "#.#", "#.#"), "B": ("##.", "#.#", "##.", "#.#", "##."),
    "C": (".##", "#..", "#..", "#..", ".##"), "D": ("##.", "#.#", "#.#", "#.#", "##."),
    "E": ("###", "#..", "##.", "#..", "###"), "F": ("###", "#..", "##.", "#..", "#.."),
    "G": (".##", "#..", "#.#", "#.#", ".##"), "H": ("#.#", "#.#", "###", "#.#", "#.#"),
    "I": ("###", ".#.", ".#.", ".#.", "###"), "J": ("..#", "..#", "..#", "#.#", ".#."),
    "K": ("#.#", "#.#", "##.", "#.#", "#.#"), "L": ("#..", "#..", "#..", "#..", "###"),
    "M": ("#.#", "###", "###", "#.#", "#.#"), "N": ("##.", "#.#", "#.#", "#.#", "#.#"),
    "O": (".#.", "#.#", "#.#", "#.#", ".#."), "P": ("##.", "#.#", "##.", "#..", "#.."),
    "Q": (".#.", "#.#", "#.#", "##.", ".##"), "R": ("##.", "#.#", "##.", "#.#", "#.#"),
    "S": (".##", "#..", ".#.", "..#", "##."), "T": ("###", ".#.", ".#.", ".#.", ".#."),
    "U": ("#.#", "#.#", "#.#", "#.#", "###"), "V": ("#.#", "#.#", "#.#", "#.#", ".#."),
    "W": ("#.#", "#.#", "###", "###", "#.#"), "X": ("#.#", "#.#", ".#.", "#.#", "#.#"),
    "Y": ("#.#", "#.#", ".#.", ".#.", ".#."), "Z": ("###", "..#", ".#.", "#..", "###"),
    "0": ("###", "#.#", "#.#", "#.#", "###"), "1": (".#.", "##.", ".#.", ".#.", "###"),
    "2": ("##.", "..#", ".#.", "#..", "###"), "3": ("##.", "..#", ".#.", "..#", "##."),
    "4": ("#.#", "#.#", "###", "..#", "..#"), "5": ("###", "#..", "##.", "..#", "##."),
    "6": (".##", "#..", "###", "#.#", "###"), "7": ("###", "..#", ".#.", ".#.", ".#."),
    "8": ("###", "#.#", "###", "#.#", "###"), "9": ("###", "#.#", "###", "..#", "##."),
    "-": ("...", "...", "###", "...", "..."), "=": ("...", "###", "...", "###", "..."),
    ".": ("...", "...", "...", "...", ".#."), ":": ("...", ".#.", "...", ".#.", "..."),
    "(": ("..#", ".#.", ".#.", ".#.", "..#"), ")": ("#..", ".#.", ".#.", ".#.", "#.."),
}
BLANK = ("...",) * 5
MASKS = {c: np.array([[p == "#" for p in row] for row in rows]) for c, rows in {**GLYPHS, " ": BLANK}.items()}


def text_width(text: str, scale: int = 2) -> int:
    """Pixels ``text`` takes: 3 columns per glyph plus one between glyphs, times ``scale``."""
    return max(4 * len(text) - 1, 0) * scale


def draw_text(image: np.ndarray, x: int, y: int, text: str, color: tuple[int, int, int], scale: int = 2) -> None:
    """Draw ``text`` (upper-cased) into ``image`` (H, W, 3) with its top-left corner at (x, y); clipped at the edges."""
    h, w = image.shape[:2]
    for k, char in enumerate(text.upper()):
        mask = np.kron(MASKS.get(char, MASKS[" "]), np.ones((scale, scale), dtype=bool))
        left = x + 4 * k * scale
        rows, cols = np.nonzero(mask)
        rows, cols = rows + y, cols + left
        inside = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
        image[rows[inside], cols[inside]] = color
