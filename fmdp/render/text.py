"""The one font of fmdp's pictures: Pillow's bundled FreeType face (``ImageFont.load_default(size)``,
the same glyphs on every machine with one Pillow version), and the width a text takes in it."""

from __future__ import annotations

import functools
import math

from PIL import ImageFont

__all__ = ["font", "text_width", "LABEL_SIZE"]

#: The labels' size in pixels (rows of pictures are a few pixels taller).
LABEL_SIZE = 12


@functools.lru_cache(maxsize=8)
def font(size: int = LABEL_SIZE) -> ImageFont.FreeTypeFont | ImageFont.ImageFont:
    """Pillow's default font at ``size`` pixels (its fixed bitmap font where Pillow lacks FreeType)."""
    return ImageFont.load_default(size=size)


def text_width(text: str, size: int = LABEL_SIZE) -> int:
    """Pixels ``text`` takes across, rounded up."""
    return int(math.ceil(font(size).getlength(text)))
