"""How long the compiled kernels take to compile, kind by kind and function by function.

Run it on a cold cache, in a fresh process:

    NUMBA_CACHE_DIR=$(mktemp -d) python scripts/compile_times.py

It runs ``curvefield compile``'s cases (``curvefield.precompile``) under numba's
``numba:compile`` event recorder (the event fires on a cache miss only) and prints the
seconds each kind of curve took, then the compile time of each function, inclusive (a
callee's time also counts in its callers), the largest first.
"""

from __future__ import annotations

import argparse
import collections
import time


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--top", type=int, default=15, help="functions to list (default 15)")
    args = parser.parse_args()
    from numba.core import event

    from curvefield import precompile

    start = time.perf_counter()
    with event.install_recorder("numba:compile") as rec:
        done = precompile.compile_all()
    total = time.perf_counter() - start
    print("seconds  kind of curve")
    for name, seconds in done:
        print(f"{seconds:7.1f}  {name}")
    print(f"{total:7.1f}  in all")
    starts: dict[str, list[float]] = collections.defaultdict(list)
    inclusive: collections.Counter[str] = collections.Counter()
    for ts, ev in rec.buffer:
        func = getattr(ev.data.get("dispatcher"), "py_func", None)
        name = f"{func.__module__}.{func.__qualname__}" if func is not None else "?"
        if ev.is_start:
            starts[name].append(ts)
        else:
            inclusive[name] += ts - starts[name].pop()
    print("\nseconds  function (inclusive)")
    for name, seconds in inclusive.most_common(args.top):
        print(f"{seconds:7.1f}  {name}")


if __name__ == "__main__":
    main()
