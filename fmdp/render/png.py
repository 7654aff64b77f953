"""PNG files of RGB images, written by Pillow (which matplotlib brings) and atomically."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
from PIL import Image

from fmdp.files import write_atomically

__all__ = ["write_png"]


def write_png(path: str | Path, image: np.ndarray) -> Path:
    """Write an (H, W, 3) uint8 array as a PNG file (a reader sees the old file or the new one); returns the path."""
    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(f"write_png: expected an (H, W, 3) uint8 image, found {image.shape} {image.dtype}")
    buffer = io.BytesIO()
    Image.fromarray(image).save(buffer, format="PNG", optimize=True)
    return write_atomically(path, buffer.getvalue())
