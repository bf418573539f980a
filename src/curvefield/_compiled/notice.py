"""One line on stderr the first time a process compiles one of the package's kernels.

A cold numba cache makes the first call of a curve kind compile for a while; without a
word the program looks hung. numba's ``numba:compile`` event fires only on a cache miss
(loading a cached kernel does not trigger it), so listening to it says exactly when a
compile starts. The line goes through :mod:`logging` (logger ``curvefield``, level
WARNING: shown by Python's last-resort handler when the application configured no
logging), so it is silenced with ``logging.getLogger("curvefield").setLevel(logging.ERROR)``.
"""

from __future__ import annotations

import logging
import threading

__all__ = ["install", "MESSAGE"]

LOGGER = logging.getLogger("curvefield")

MESSAGE = ("compiling curvefield's kernels for this kind of curve (once: they are cached on disk; "
           "`curvefield compile` builds them all ahead of time)")

_lock = threading.Lock()
_state = {"installed": False, "said": False}  # once per process, as warnings' 'once' registry


def install() -> None:
    """Listen to numba's compile events (idempotent); called once numba is imported."""
    with _lock:
        if _state["installed"]:
            return
        _state["installed"] = True
    from numba.core import event

    class _FirstCompile(event.Listener):
        def on_start(self, ev):
            func = getattr(ev.data.get("dispatcher"), "py_func", None)
            if func is None or not getattr(func, "__module__", "").startswith("curvefield."):
                return
            with _lock:
                if _state["said"]:
                    return
                _state["said"] = True
            LOGGER.warning(MESSAGE)

        def on_end(self, ev):
            pass

    event.register("numba:compile", _FirstCompile())
