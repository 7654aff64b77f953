"""Compiled loops over the compiled tables: the numba step and its xorshift stream (jit), and the
straight-line numba source generated per model structure (codegen)."""
