"""numba's decorators, or stand-ins when numba is missing.

The stand-ins keep the compiled modules importable without numba (pytest imports every
module of the package to collect doctests); they are never used for computing, since
:func:`curvefield._compiled.available` is then False and no kernel is built.
"""

from __future__ import annotations

try:
    from numba import get_num_threads, njit, prange
except ImportError:  # pragma: no cover - exercised only without numba
    prange = range

    def get_num_threads() -> int:
        return 1

    def njit(*args, **kwargs):
        if len(args) == 1 and callable(args[0]) and not kwargs:
            return args[0]
        return lambda f: f

__all__ = ["njit", "prange", "get_num_threads"]
