"""Rendering: text descriptions of a model, drawings of its networks, and PNG pictures (a PNG
writer and a bitmap font: no imaging library)."""
