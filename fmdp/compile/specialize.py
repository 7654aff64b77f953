"""Compiled loops specialized to the kernels they call, and kept in numba's disk cache.

A loop that takes a kernel as an argument (a domain's generated step, a schema's generated
candidates kernel) is compiled again in every process: the argument's numba type is the kernel's
dispatcher, a new object each time, so numba's disk cache never finds it (a higher-order function
is not cacheable).  In the deictic game that was 15 s of compilation per reading before a run's
first step, in each worker process.

Instead such a loop is written once as a plain Python function that calls its kernels by global
names (a *template*), and :func:`specialized` makes one numba function per choice of kernels: the
template's code with those names bound to the kernels, under a name that carries the kernels'
identities.  Each specialization is then an ordinary cacheable numba function — its kernels are
constants linked into it — with its own entry in numba's cache, beside the template's file.

The identity of a kernel is its module, its name and a hash of its bytecode and closure (a generated
module's name already carries its source's hash), so that editing a kernel's body gives a new entry.  Like
every numba cache entry, one is invalidated when the template's own file changes; a change to a
function that a kernel calls in turn is not seen (numba's rule for all cached functions), which
only matters while editing fmdp itself (remove the ``__pycache__`` ``*.nbi``/``*.nbc`` files).
"""

from __future__ import annotations

import functools
import hashlib
import types

import numba

__all__ = ["specialized", "kernel_identity"]

_MADE: dict[tuple, object] = {}


@functools.lru_cache(maxsize=None)
def kernel_identity(kernel) -> str:
    """``module.name#hash`` of a numba function (or a plain Python function): the hash covers its
    bytecode, its constants and what its closure holds (two closures of one factory differ)."""
    function = getattr(kernel, "py_func", kernel)
    cells = [_cell_identity(cell.cell_contents) for cell in function.__closure__ or ()]
    body = function.__code__.co_code + repr((function.__code__.co_consts, cells)).encode()
    return f"{function.__module__}.{function.__qualname__}#{hashlib.sha256(body).hexdigest()[:12]}"


def _cell_identity(value) -> str:
    return kernel_identity(value) if callable(value) and hasattr(getattr(value, "py_func", value), "__code__") else repr(value)


def specialized(template, **kernels):
    """The numba function (``cache=True, nogil=True, error_model="numpy"``) of ``template`` with the
    global names in ``kernels`` bound to those kernels; made once per process and choice of kernels."""
    missing = [name for name in kernels if name not in template.__code__.co_names]
    if missing:
        raise TypeError(f"{template.__qualname__} calls no global named {', '.join(missing)}")
    identities = tuple(sorted((name, kernel_identity(kernel)) for name, kernel in kernels.items()))
    key = (template, identities)
    if key not in _MADE:
        digest = hashlib.sha256(repr(identities).encode()).hexdigest()[:16]
        bound = dict(template.__globals__, **kernels)
        function = types.FunctionType(template.__code__, bound, template.__name__, template.__defaults__, template.__closure__)
        function.__qualname__ = f"{template.__qualname__}__{digest}"  # its own cache files
        function.__module__ = template.__module__
        function.__doc__ = template.__doc__
        _MADE[key] = numba.njit(cache=True, nogil=True, error_model="numpy")(function)
    return _MADE[key]
