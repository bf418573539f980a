"""numba's decorators, or stand-ins when numba is missing.

The stand-ins keep the compiled modules importable without numba (pytest imports every
module of the package to collect doctests); they are never used for computing, since
:func:`curvefield._compiled.available` is then False and no kernel is built.
"""

from __future__ import annotations

import hashlib
import pathlib

STAMP = "curvefield-kernels.stamp"


def drop_stale_cache(folder: pathlib.Path | None = None) -> bool:
    """Delete numba's cached kernels of this package when any of its sources changed.

    numba keys a function's cache on its own file's timestamp, but a kernel inlines code
    from the other modules here: an edit to one of them would load stale machine code
    (wrong results, or a crash). The digest of all the sources is kept next to the cache;
    when it differs, every ``*.nbi``/``*.nbc`` file is removed and compiled again. Returns
    whether the cache was dropped. A read-only install (numba then caches elsewhere, keyed
    on the installed files) is left alone.
    """
    folder = pathlib.Path(__file__).parent if folder is None else folder
    digest = hashlib.sha256(b"".join(f.read_bytes() for f in sorted(folder.glob("*.py")))).hexdigest()
    cache = folder / "__pycache__"
    stamp = cache / STAMP
    try:
        if stamp.read_text() == digest:
            return False
    except OSError:
        pass
    try:
        cache.mkdir(exist_ok=True)
        for f in list(cache.glob("*.nbi")) + list(cache.glob("*.nbc")):
            f.unlink(missing_ok=True)
        stamp.write_text(digest)
    except OSError:
        return False
    return True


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

else:
    drop_stale_cache()  # before any kernel loads its cache

__all__ = ["njit", "prange", "get_num_threads", "drop_stale_cache"]
