"""Rendering: text descriptions of a model, drawings of its networks, curves over runs, and
pictures of states (drawn by Pillow, written as PNG files)."""
