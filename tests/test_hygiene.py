"""Package hygiene: lint and type checks pass, the public API is annotated, the package
ships its type information, the command line lists its commands and the changelog
knows the version.

ruff and mypy run as ``python -m ...`` from the repository root with the configuration
of ``pyproject.toml`` (``[tool.ruff]``, ``[tool.mypy]``); each test is skipped when its
tool is not installed (``pip install curvefield[lint]``). mypy keeps its cache in the
repository's ``.mypy_cache`` (ignored by git): a cold run takes about 20 s here, a warm
one a second or two.
"""

from __future__ import annotations

import functools
import importlib
import importlib.resources
import importlib.util
import inspect
import pathlib
import re
import subprocess
import sys
import types
from collections.abc import Callable

import pytest

import curvefield

ROOT = pathlib.Path(__file__).resolve().parents[1]

#: The modules whose public names (``__all__``) must be fully annotated.
PUBLIC_MODULES = ("curvefield", "curvefield.curves", "curvefield.analysis", "curvefield.sim", "curvefield.guidance",
                  "curvefield.sweep", "curvefield.animate")
#: The subcommands of ``curvefield``.
SUBCOMMANDS = ("reproduce", "bench", "sweep", "field", "simulate", "compile")
# Dunder methods that are part of a class's public interface (the others are Python's protocol).
_PUBLIC_DUNDERS = ("__init__", "__call__")
_TOOL_TIMEOUT = 600  # seconds: a cap, far above the ~20 s of a cold mypy run on 2 cores


def _tool(name: str) -> list[str]:
    if importlib.util.find_spec(name) is None:
        pytest.skip(f"{name} is not installed (pip install curvefield[lint])")
    return [sys.executable, "-m", name]


def _run(cmd: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=_TOOL_TIMEOUT, check=False)


# ----- (a), (b): ruff and mypy -----

def test_ruff_check_passes():
    proc = _run(_tool("ruff") + ["check", "--no-cache", "--output-format", "concise", "."])
    if proc.returncode != 0:
        pytest.fail(f"ruff check found problems:\n{proc.stdout}\n{proc.stderr}", pytrace=False)


def test_mypy_passes():
    cmd = _tool("mypy") + ["--config-file", str(ROOT / "pyproject.toml"), "--cache-dir", str(ROOT / ".mypy_cache")]
    proc = _run(cmd)
    if proc.returncode != 0:
        pytest.fail(f"mypy found problems:\n{proc.stdout}\n{proc.stderr}", pytrace=False)


# ----- (c): the public API is annotated -----

def missing_annotations(func: Callable[..., object], qualname: str, *, bound: bool = False) -> list[str]:
    """What ``func``'s signature leaves unannotated, one message per parameter or return.

    ``bound``: ``func`` is a method as found on its class (its first parameter, ``self``
    or ``cls``, needs no annotation).
    """
    try:
        sig = inspect.signature(func)
    except (TypeError, ValueError):  # a builtin without a signature: nothing of ours to annotate
        return []
    params = list(sig.parameters.values())
    if bound and params and params[0].kind in (inspect.Parameter.POSITIONAL_ONLY,
                                                inspect.Parameter.POSITIONAL_OR_KEYWORD):
        params = params[1:]
    out = [f"{qualname}: parameter {p.name!r} has no annotation" for p in params
           if p.annotation is inspect.Parameter.empty]
    if sig.return_annotation is inspect.Signature.empty:
        out.append(f"{qualname}: no return annotation")
    return out


def _class_members(cls: type) -> list[tuple[str, Callable[..., object], bool]]:
    """``(name, function, bound)`` for the public methods and properties of ``cls`` that
    curvefield defines (in ``cls`` or in a curvefield base class)."""
    members: dict[str, tuple[Callable[..., object], bool]] = {}
    for klass in reversed(cls.__mro__):  # subclasses last: their definitions win
        if not klass.__module__.startswith("curvefield"):
            continue
        for name, member in vars(klass).items():
            if name.startswith("_") and name not in _PUBLIC_DUNDERS:
                continue
            if isinstance(member, property):
                if member.fget is not None:
                    members[name] = (member.fget, True)
            elif isinstance(member, functools.cached_property):
                members[name] = (member.func, True)
            elif isinstance(member, staticmethod):
                members[name] = (member.__func__, False)
            elif isinstance(member, classmethod):
                members[name] = (member.__func__, True)
            elif inspect.isfunction(member):
                members[name] = (member, True)
    return [(name, f, b) for name, (f, b) in members.items()]


def public_annotation_problems(objects: dict[str, object]) -> list[str]:
    """Every missing annotation of the callables in ``objects`` (qualified name -> object):
    functions, and for classes their ``__init__``, ``__call__``, public methods and properties."""
    problems: list[str] = []
    seen: set[int] = set()  # each function once, under the first name it is found by
    for qualname, obj in objects.items():
        if inspect.isclass(obj):
            for name, func, bound in _class_members(obj):
                if id(func) not in seen:
                    seen.add(id(func))
                    problems += missing_annotations(func, f"{qualname}.{name}", bound=bound)
        elif callable(obj) and id(obj) not in seen:
            seen.add(id(obj))
            problems += missing_annotations(obj, qualname)
    return problems


def public_objects(module_names: tuple[str, ...]) -> dict[str, object]:
    """The objects named by the ``__all__`` of the modules (and of the curvefield modules
    that an ``__all__`` itself exports, such as ``curvefield.gains``)."""
    out: dict[str, object] = {}
    todo = list(module_names)
    done: set[str] = set()
    while todo:  # capped: each curvefield module is visited once
        name = todo.pop(0)
        if name in done:
            continue
        done.add(name)
        module = importlib.import_module(name)
        exported = getattr(module, "__all__", None)
        assert exported is not None, f"{name} has no __all__"
        for attr in exported:
            obj = getattr(module, attr)
            if isinstance(obj, types.ModuleType):
                if obj.__name__.startswith("curvefield"):
                    todo.append(obj.__name__)
                continue
            out.setdefault(f"{name}.{attr}", obj)
    return out


def test_public_api_is_fully_annotated():
    objects = public_objects(PUBLIC_MODULES)
    # The walk itself must see the API: a few names every module exports.
    for name in ("curvefield.VectorField", "curvefield.curves.from_formulas", "curvefield.analysis.local_speed",
                 "curvefield.sim.simulate_integrator", "curvefield.guidance.Guidance", "curvefield.sweep.run_sweep",
                 "curvefield.animate.animate", "curvefield.gains.as_gain"):
        assert name in objects, f"{name} is not found among the public names"
    problems = public_annotation_problems(objects)
    assert not problems, "public callables without annotations:\n" + "\n".join(problems)


def _dummy_unannotated(a, b: int, *args, c=1, **kwargs):
    return a


def _dummy_annotated(a: int, *args: float, c: int = 1, **kwargs: str) -> int:
    return a


class _DummyClass:
    def __init__(self, x):
        self.x = x

    def __call__(self, y: int) -> int:
        return y

    def method(self, y: int):
        return y

    def fine(self, y: int) -> int:
        return y

    @property
    def value(self):
        return self.x

    @staticmethod
    def helper(z) -> int:
        return z

    @classmethod
    def make(cls, x: int) -> _DummyClass:
        return cls(x)

    def _private(self, anything):
        return anything


_DummyClass.__module__ = "curvefield._dummy"  # the walk inspects curvefield's classes only


def test_annotation_check_finds_what_is_missing():
    """The check above can fail: it reports each unannotated parameter and return, and
    only those."""
    found = missing_annotations(_dummy_unannotated, "f")
    assert found == ["f: parameter 'a' has no annotation", "f: parameter 'args' has no annotation",
                     "f: parameter 'c' has no annotation", "f: parameter 'kwargs' has no annotation",
                     "f: no return annotation"]
    assert missing_annotations(_dummy_annotated, "g") == []
    problems = public_annotation_problems({"C": _DummyClass, "f": _dummy_unannotated, "g": _dummy_annotated})
    assert sorted(problems) == sorted([
        "C.__init__: parameter 'x' has no annotation",
        "C.__init__: no return annotation",
        "C.method: no return annotation",
        "C.value: no return annotation",
        "C.helper: parameter 'z' has no annotation",
        *found,
    ])


def test_annotation_check_ignores_classes_from_elsewhere():
    class Outside(ValueError):  # like an exception class that keeps ValueError's __init__
        pass

    Outside.__module__ = "somewhere.else"
    assert public_annotation_problems({"E": Outside}) == []


# ----- (d): py.typed ships -----

def test_py_typed_ships_with_the_package():
    marker = importlib.resources.files("curvefield").joinpath("py.typed")
    assert marker.is_file(), "curvefield/py.typed is missing: type checkers would ignore the annotations"


def test_py_typed_is_package_data():
    tomllib = pytest.importorskip("tomllib" if sys.version_info >= (3, 11) else "tomli")
    config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    data = config["tool"]["setuptools"]["package-data"]
    assert "py.typed" in data.get("curvefield", []), "pyproject.toml must list py.typed in the package data"


# ----- (e): the command line -----

def test_cli_help_lists_every_subcommand():
    proc = subprocess.run([sys.executable, "-m", "curvefield", "--help"], capture_output=True, text=True,
                          timeout=120, cwd=ROOT, check=False)
    assert proc.returncode == 0, proc.stderr
    # The commands are the entries of the "positional arguments" section, not the examples below it.
    section = proc.stdout.split("positional arguments:", 1)[1].split("options:", 1)[0]
    listed = set(re.findall(r"^ {4}([a-z][\w-]*)", section, flags=re.MULTILINE))
    missing = set(SUBCOMMANDS) - listed
    assert not missing, f"curvefield --help does not list {sorted(missing)}:\n{proc.stdout}"


# ----- (f): the changelog and the version -----

def _changelog_versions() -> list[str]:
    text = (ROOT / "CHANGELOG.md").read_text(encoding="utf-8")
    return re.findall(r"^## \[([^\]]+)\]", text, flags=re.MULTILINE)


def test_changelog_has_a_section_for_the_version():
    versions = _changelog_versions()
    assert curvefield.__version__ in versions, (
        f"CHANGELOG.md has no section '## [{curvefield.__version__}]' (it has {versions})"
    )


def test_version_matches_pyproject():
    tomllib = pytest.importorskip("tomllib" if sys.version_info >= (3, 11) else "tomli")
    config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    assert config["project"]["version"] == curvefield.__version__
