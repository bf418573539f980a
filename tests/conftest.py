"""Shared test configuration: the core modules carry the ``core`` marker.

The README's test command runs the whole suite, then the ``core`` tests again with
``CURVEFIELD_NO_COMPILED=1`` so that the compiled and the numpy paths both pass them.
"""

from __future__ import annotations

import pytest

CORE_MODULES = {
    "test_curves.py",
    "test_projection.py",
    "test_field.py",
    "test_gains.py",
    "test_analysis.py",
    "test_letters.py",
    "test_properties.py",
    "test_one_point.py",
    "test_open_ends.py",
    "test_torus_ties.py",
}


@pytest.fixture(scope="session", autouse=True)
def compiled_kernels():
    """Every kernel the package ships, compiled once before the first test (``curvefield
    compile``: ~40 s on an empty cache, milliseconds on a warm one). Tests that start
    processes (the CLI, reproduce's workers, Dask workers, ROS 2 nodes) then load them from
    the cache instead of compiling the same kernels side by side."""
    from curvefield import _compiled, precompile

    if _compiled.available():
        precompile.compile_all()


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.path.name in CORE_MODULES:
            item.add_marker(pytest.mark.core)
