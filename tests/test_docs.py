"""The documentation runs: every ```python block of docs/*.md, the site's strict build, the gallery.

Blocks of one page run in order in one namespace (a page is one session), in a
temporary directory, with matplotlib's Agg backend and stdout captured. A failure names
the page, the block's number and its first line in the file.

Three markers, HTML comments that the site does not show, change what runs:

- ``<!-- docs-test: skip: REASON -->`` on the line before a fence: that block is only
  compiled, not run (for a loop that needs minutes). The reason is required.
- ``<!-- docs-test: requires MODULE, MODULE -->``: the blocks after it (to the end of
  the page: they share one namespace) run only when those modules import (optional
  extras); without them the page stops there and the test is reported as skipped. At
  the top of a page it covers the whole page.
- ``<!-- docs-test: output -->`` on the line before a fence (```text): that block is the
  output of the python block before it, and the test compares them (line by line,
  trailing spaces ignored), so the numbers a page prints are the numbers the code gives.
"""

from __future__ import annotations

import contextlib
import importlib.util
import io
import os
import re
import shutil
import subprocess
import sys
import traceback
from dataclasses import dataclass, replace
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
MKDOCS_YML = ROOT / "mkdocs.yml"
PAGES = sorted(p.relative_to(DOCS).as_posix() for p in DOCS.rglob("*.md") if "gallery" not in p.parent.parts)

_FENCE = re.compile(r"^(?P<indent>[ \t]*)(?P<fence>`{3,}|~{3,})[ \t]*(?P<info>[^\n`]*)$")
_MARKER = re.compile(r"<!--\s*docs-test:\s*(?P<body>.*?)\s*-->")
_SKIP = re.compile(r"^skip:\s*(?P<reason>\S.*)$")
_REQUIRES = re.compile(r"^requires\s+(?P<mods>[\w.]+(\s*,\s*[\w.]+)*)$")
_NOT_RUN_PYTHON = ("py", "python3", "py3")  # spellings of Python code that the runner would miss


@dataclass(frozen=True)
class Block:
    """One fenced code block of a page."""

    number: int  # 1-based among the page's python blocks
    line: int  # 1-based line of its first code line
    language: str
    code: str
    skip: str | None  # the reason, when marked not to run
    requires: tuple[str, ...]  # modules this block and the ones before it need
    output: str | None = None  # the output the page shows for it, when marked


def parse_page(text: str) -> tuple[list[Block], list[str]]:
    """The page's python blocks and the errors of its markers (unknown or misplaced) and fences."""
    lines = text.splitlines()
    blocks: list[Block] = []
    requires: list[str] = []
    errors: list[str] = []
    pending_skip: tuple[int, str] | None = None
    pending_output: int | None = None
    i, number = 0, 0
    while i < len(lines):  # capped: i advances on every pass
        line = lines[i]
        m = _MARKER.search(line)
        if m:
            body = m.group("body")
            if (s := _SKIP.match(body)) is not None:
                pending_skip = (i + 1, s.group("reason"))
            elif (r := _REQUIRES.match(body)) is not None:
                requires += [x.strip() for x in r.group("mods").split(",")]
            elif body == "output":
                pending_output = i + 1
            else:
                errors.append(f"line {i + 1}: unknown docs-test marker {body!r} (expected 'skip: REASON', "
                              "'requires MODULE, ...' or 'output')")
            i += 1
            continue
        f = _FENCE.match(line)
        if f is None:
            if line.strip() and pending_skip is not None:
                errors.append(f"line {pending_skip[0]}: a skip marker must be followed by a ```python fence")
                pending_skip = None
            if line.strip() and pending_output is not None:
                errors.append(f"line {pending_output}: an output marker must be followed by a fence")
                pending_output = None
            i += 1
            continue
        indent, fence, info = f.group("indent"), f.group("fence"), f.group("info").strip()
        language = info.split()[0].lstrip(".{") if info else ""
        close = re.compile(rf"^{re.escape(indent)}{re.escape(fence[0])}{{{len(fence)},}}[ \t]*$")
        j = i + 1
        while j < len(lines) and not close.match(lines[j]):
            j += 1
        if j == len(lines):
            errors.append(f"line {i + 1}: a fence that is never closed")
        body = [ln[len(indent):] if ln.startswith(indent) else ln.lstrip() for ln in lines[i + 1:j]]
        if pending_output is not None:
            if not blocks or blocks[-1].output is not None or blocks[-1].skip or language == "python":
                errors.append(f"line {pending_output}: an output marker must follow a python block that runs "
                              "and precede a non-python fence")
            else:
                blocks[-1] = replace(blocks[-1], output="\n".join(body))
            pending_output = None
        elif language == "python":
            number += 1
            reason = pending_skip[1] if pending_skip else None
            blocks.append(Block(number, i + 2, language, "\n".join(body) + "\n", reason, tuple(requires)))
        elif language in _NOT_RUN_PYTHON:
            errors.append(f"line {i + 1}: ```{language} is not run; write ```python")
        elif pending_skip is not None:
            errors.append(f"line {pending_skip[0]}: a skip marker must be followed by a ```python fence, "
                          f"got ```{language}")
        pending_skip = None
        i = j + 1
    if pending_skip is not None:
        errors.append(f"line {pending_skip[0]}: a skip marker at the end of the page")
    if pending_output is not None:
        errors.append(f"line {pending_output}: an output marker at the end of the page")
    return blocks, errors


def _importable(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:  # a dotted name whose parent is missing
        return False


def _read(page: str) -> str:
    return (DOCS / page).read_text(encoding="utf-8")


# ----------------------------------------------------------------------------------------
# The parser itself: a broken parser would make every page pass.
# ----------------------------------------------------------------------------------------

def test_parse_page_finds_blocks_markers_and_errors():
    text = "\n".join([
        "<!-- docs-test: requires json -->",
        "```python",
        "a = 1",
        "```",
        "```bash",
        "echo no",
        "```",
        "!!! note",
        "    ```python",
        "    b = a + 1",
        "    ```",
        "<!-- docs-test: requires math, os.path -->",
        "<!-- docs-test: skip: needs minutes -->",
        "````python",
        "while True: pass",
        "````",
        "<!-- docs-test: skip: dangling -->",
        "text",
        "<!-- docs-test: frobnicate -->",
        "```py",
        "c = 3",
        "```",
    ])
    blocks, errors = parse_page(text)
    assert [(b.number, b.line, b.code, b.skip) for b in blocks] == [
        (1, 3, "a = 1\n", None), (2, 10, "b = a + 1\n", None), (3, 15, "while True: pass\n", "needs minutes")]
    assert [b.requires for b in blocks] == [("json",), ("json",), ("json", "math", "os.path")]
    assert len(errors) == 3 and "followed by" in errors[0] and "frobnicate" in errors[1] and "```py" in errors[2]


def test_output_blocks_attach_to_the_python_block_before_them():
    text = "\n".join(["```python", "print(1)", "```", "<!-- docs-test: output -->", "```text", "1", "```",
                     "<!-- docs-test: output -->", "```text", "2", "```"])
    blocks, errors = parse_page(text)
    assert [b.output for b in blocks] == ["1"]
    assert len(errors) == 1 and "output marker" in errors[0]
    assert run_blocks("demo.md", blocks) is None
    wrong = [replace(blocks[0], output="2")]
    with pytest.raises(BlockFailed, match="but the page shows"):
        run_blocks("demo.md", wrong)


def test_every_page_has_known_markers_and_closed_fences():
    bad = {page: parse_page(_read(page))[1] for page in PAGES}
    assert not {k: v for k, v in bad.items() if v}


# Pages of prose and tables only; every other page shows code that runs.
PAGES_WITHOUT_CODE = {"index.md", "speed.md", "gallery.md", "reliability.md"}


def test_guide_pages_show_code_and_skips_are_rare():
    blocks = {page: parse_page(_read(page))[0] for page in PAGES}
    no_code = {p for p, b in blocks.items() if not b}
    assert no_code == PAGES_WITHOUT_CODE | {p for p in PAGES if p.startswith("api/")}
    skipped = [(page, b.number) for page, bs in blocks.items() for b in bs if b.skip]
    assert len(skipped) <= 2, f"blocks marked not to run: {skipped}"


# ----------------------------------------------------------------------------------------
# Every block runs.
# ----------------------------------------------------------------------------------------

@pytest.fixture
def agg_backend(monkeypatch):
    monkeypatch.setenv("MPLBACKEND", "Agg")
    if importlib.util.find_spec("matplotlib") is None:
        yield
        return
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    yield
    plt.close("all")


class BlockFailed(AssertionError):
    """A block of a page that does not compile or raises; the message names page, block and line."""


def run_blocks(page: str, blocks: list[Block]) -> str | None:
    """Run ``blocks`` in order in one namespace; the reason to skip the rest, or None when all ran.

    Raises
    ------
    BlockFailed
        A block does not compile (skipped blocks are compiled too) or raises.
    """
    namespace: dict = {"__name__": f"docs_{Path(page).stem}"}
    for b in blocks:
        where = f"docs/{page}, block {b.number} (line {b.line})"
        try:
            code = compile(b.code, f"docs/{page}:block{b.number}", "exec")
        except SyntaxError as exc:
            raise BlockFailed(f"{where} does not compile: {exc}") from None
        if b.skip:
            continue
        missing = [m for m in b.requires if not _importable(m)]
        if missing:
            return f"docs/{page} from block {b.number} on needs {', '.join(missing)}"
        out = io.StringIO()
        try:
            with contextlib.redirect_stdout(out):
                exec(code, namespace)
        except Exception:
            raise BlockFailed(f"{where} raised:\n{traceback.format_exc()}\nits output:\n{out.getvalue()}") from None
        if b.output is not None and _lines(out.getvalue()) != _lines(b.output):
            raise BlockFailed(f"{where} printed\n{out.getvalue()}\nbut the page shows\n{b.output}")
    return None


def _lines(text: str) -> list[str]:
    return [ln.rstrip() for ln in text.strip("\n").splitlines()]


def test_run_blocks_names_the_failing_block_and_shares_the_namespace():
    text = "\n".join(["```python", "x = 2", "```", "", "```python", "assert x == 2", "print('seen')",
                     "assert x == 3, 'x is not 3'", "```"])
    blocks, _ = parse_page(text)
    with pytest.raises(BlockFailed, match=r"(?s)docs/demo.md, block 2 \(line 6\) raised.*x is not 3.*seen"):
        run_blocks("demo.md", blocks)
    with pytest.raises(BlockFailed, match=r"block 1 \(line 2\) does not compile"):
        run_blocks("demo.md", parse_page("```python\nif:\n```")[0])
    later = parse_page("```python\ny = 1\n```\n<!-- docs-test: requires no_such_module_xyz -->\n"
                       "```python\nraise SystemExit\n```")[0]
    assert run_blocks("demo.md", later) == "docs/demo.md from block 2 on needs no_such_module_xyz"


@pytest.mark.parametrize("page", [p for p in PAGES if parse_page(_read(p))[0]])
def test_page_blocks_run(page, tmp_path, monkeypatch, agg_backend):
    blocks, _ = parse_page(_read(page))
    monkeypatch.chdir(tmp_path)
    skipped = run_blocks(page, blocks)
    if skipped is not None:
        pytest.skip(skipped)


# ----------------------------------------------------------------------------------------
# The site: the pages in the nav, the install page and the extras, the gallery, the build.
# ----------------------------------------------------------------------------------------

def _nav_pages(nav) -> list[str]:
    out = []
    for item in nav:  # the nav is a list of {title: page-or-list}
        value = next(iter(item.values())) if isinstance(item, dict) else item
        out += _nav_pages(value) if isinstance(value, list) else [value]
    return out


def test_every_page_is_in_the_nav_and_every_nav_entry_exists():
    yaml = pytest.importorskip("yaml")
    config = yaml.safe_load(MKDOCS_YML.read_text(encoding="utf-8"))
    nav = _nav_pages(config["nav"])
    assert sorted(nav) == PAGES
    assert len(set(nav)) == len(nav)


def _api_directives() -> dict[str, bool]:
    """``{identifier: covers_members}`` of the ``::: identifier`` directives of docs/api/."""
    out = {}
    for page in (DOCS / "api").glob("*.md"):
        lines = page.read_text(encoding="utf-8").splitlines()
        for i, line in enumerate(lines):
            if line.startswith("::: "):
                options = []
                for nxt in lines[i + 1:]:  # the directive's indented options
                    if nxt and not nxt.startswith(" "):
                        break
                    options.append(nxt.strip())
                out[line[4:].strip()] = "members: false" not in options
    return out


def _resolve(identifier: str):
    """The object a dotted name of the package stands for (a module, or an attribute of one)."""
    import importlib

    parts = identifier.split(".")
    for k in range(len(parts), 0, -1):  # the longest importable prefix, then attributes
        try:
            obj = importlib.import_module(".".join(parts[:k]))
        except ImportError:
            continue
        for attr in parts[k:]:
            obj = getattr(obj, attr)
        return obj
    raise ImportError(identifier)


@pytest.mark.parametrize("module", ["curvefield", "curvefield.curves", "curvefield.analysis", "curvefield.sim"])
def test_api_reference_documents_every_public_name(module):
    import types

    documented = set()
    for identifier, members in _api_directives().items():
        obj = _resolve(identifier)
        documented.add(id(obj))
        if members and isinstance(obj, types.ModuleType):
            documented.update(id(getattr(obj, n)) for n in getattr(obj, "__all__", ()))
    mod = _resolve(module)
    names = [n for n in mod.__all__ if not isinstance(getattr(mod, n), types.ModuleType)]
    missing = [n for n in names if id(getattr(mod, n)) not in documented]
    assert not missing, f"docs/api/ documents none of {module}.{missing} (add a '::: {module}.NAME' directive)"


def _extras_named_in_code() -> set[str]:
    names = set()
    for path in (ROOT / "src" / "curvefield").rglob("*.py"):
        for group in re.findall(r"pip install [\"']?curvefield\[([\w,]+)\]", path.read_text(encoding="utf-8")):
            names.update(group.split(","))
    return names


def _extras_in_pyproject() -> set[str]:
    text = (ROOT / "pyproject.toml").read_text(encoding="utf-8")
    block = text.split("[project.optional-dependencies]", 1)[1].split("\n[", 1)[0]
    return set(re.findall(r"^([\w-]+)\s*=", block, flags=re.MULTILINE))


def test_install_page_names_every_extra():
    page = _read("install.md")
    on_page = set(re.findall(r'pip install "curvefield\[([\w-]+)\]"', page))
    wanted = _extras_named_in_code() | _extras_in_pyproject()
    assert wanted, "the search for extras found none"
    assert wanted <= on_page, f"extras missing from docs/install.md: {sorted(wanted - on_page)}"


def _docs_module(name: str):
    spec = importlib.util.spec_from_file_location(f"docs_{name}", DOCS / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_gallery_page_lists_the_registry_figures():
    from curvefield.experiments import EXPERIMENTS

    listed = re.findall(r"`(\w+\.png)`", _read("gallery.md"))
    assert listed == [f for e in EXPERIMENTS for f in e.figures]


def test_gallery_copies_and_embeds_only_the_figures_present(tmp_path):
    gallery = _docs_module("gen_gallery")
    src, docs = tmp_path / "reproduction", tmp_path / "docs"
    src.mkdir()
    (docs / "gallery").mkdir(parents=True)
    (src / "fig04_letters.png").write_bytes(b"\x89PNG\r\n\x1a\n")
    (src / "notes.txt").write_text("not a figure")
    (docs / "gallery" / "stale.png").write_bytes(b"old")
    copied = gallery.copy_figures(src, docs / "gallery")
    assert [p.name for p in copied] == ["fig04_letters.png"]
    assert sorted(p.name for p in (docs / "gallery").iterdir()) == ["fig04_letters.png"]
    text = "a\n<!-- gallery:fig04_letters.png -->\nb\n<!-- gallery:fig13_torus.png -->\n"
    out = gallery.embed(text, docs / "gallery")
    assert "![fig04_letters.png](gallery/fig04_letters.png)" in out
    assert "fig13_torus.png" in out and "![fig13_torus.png]" not in out
    with pytest.raises(FileNotFoundError, match="no PNG"):
        gallery.copy_figures(tmp_path / "empty_missing", docs / "gallery")


def test_gallery_markers_name_listed_figures():
    page = _read("gallery.md")
    assert re.findall(r"<!-- gallery:(\w+\.png) -->", page) == re.findall(r"`(\w+\.png)`", page)


def test_gallery_script_reports_a_missing_source(tmp_path, capsys):
    gallery = _docs_module("gen_gallery")
    assert gallery.main([str(tmp_path / "nowhere"), "--dest", str(tmp_path / "out")]) == 1
    assert "curvefield reproduce" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


class _Page:
    def __init__(self, src_uri):
        self.file = type("File", (), {"src_uri": src_uri})()


def test_hooks_embed_only_on_the_gallery_page(tmp_path):
    hooks = _docs_module("hooks")
    (tmp_path / "gallery").mkdir()
    (tmp_path / "gallery" / "fig13_torus.png").write_bytes(b"\x89PNG\r\n\x1a\n")
    text = "<!-- gallery:fig13_torus.png -->"
    config = {"docs_dir": str(tmp_path)}
    assert hooks.on_page_markdown(text, _Page("gallery.md"), config, None) == \
        "![fig13_torus.png](gallery/fig13_torus.png)"
    assert hooks.on_page_markdown(text, _Page("index.md"), config, None) == text


def test_hooks_turn_sphinx_roles_into_optional_cross_references():
    hooks = _docs_module("hooks")
    html = ("see :class:<code>~curvefield.sim.BoundedRandom</code>, :func:<code>analysis.local_speed</code> "
            "and :meth:<code>reset</code>; keep <code>x</code> and a:b:<code>c</code>")
    out = hooks.cross_references(html)
    assert '<autoref identifier="curvefield.sim.BoundedRandom" optional><code>BoundedRandom</code></autoref>' in out
    assert '<autoref identifier="curvefield.analysis.local_speed" optional><code>analysis.local_speed</code>' in out
    assert '<autoref identifier="curvefield.reset" optional><code>reset</code></autoref>' in out
    assert out.endswith("keep <code>x</code> and a:b:<code>c</code>")


@pytest.mark.skipif(importlib.util.find_spec("mkdocs") is None or importlib.util.find_spec("mkdocstrings") is None,
                    reason="mkdocs and mkdocstrings are not installed (pip install curvefield[docs])")
def test_mkdocs_build_strict(tmp_path):
    site = tmp_path / "site"
    env = dict(os.environ, MPLBACKEND="Agg", NO_MKDOCS_2_WARNING="1")
    proc = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--quiet", "-f", str(MKDOCS_YML),
                           "-d", str(site)],
                          capture_output=True, text=True, timeout=120, cwd=ROOT, env=env, check=False)
    assert proc.returncode == 0, f"mkdocs build --strict failed:\n{proc.stdout}\n{proc.stderr}"
    assert (site / "index.html").is_file()
    api = (site / "api" / "curvefield" / "index.html").read_text(encoding="utf-8")
    assert 'id="curvefield.VectorField"' in api and 'id="curvefield.FieldSample"' in api
    extras = (site / "api" / "extras" / "index.html").read_text(encoding="utf-8")
    assert 'href="../curvefield/#curvefield.VectorField"' in extras      # a role resolved across pages
    for html in (site / "api").rglob("*.html"):
        assert not re.search(r":(func|class|meth|mod):<code>", html.read_text(encoding="utf-8")), html
    shutil.rmtree(site)


def test_first_curve_page_shows_the_readme_example():
    readme = re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(encoding="utf-8"), flags=re.S)
    assert readme, "the README shows a Python example"
    assert readme[0] == parse_page(_read("first-curve.md"))[0][0].code


def test_package_ships_the_typing_marker():
    assert (ROOT / "src" / "curvefield" / "py.typed").is_file()


def test_changelog_has_the_current_version():
    import curvefield

    text = (ROOT / "CHANGELOG.md").read_text(encoding="utf-8")
    assert text.startswith("# Changelog")
    assert re.search(rf"^## \[{re.escape(curvefield.__version__)}\]", text, flags=re.MULTILINE)
