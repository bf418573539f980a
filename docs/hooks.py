"""The site's mkdocs hooks (``hooks:`` in mkdocs.yml).

- The gallery page embeds the figures present in ``docs/gallery/`` (see ``gen_gallery.py``).
- The docstrings cite other objects in Sphinx's roles (``:func:`analysis.local_speed```),
  which mkdocstrings leaves as text; they become cross-references to the API pages,
  plain code where the name is not documented.
"""

from __future__ import annotations

import importlib.util
import re
from html import escape
from pathlib import Path

_HERE = Path(__file__).resolve().parent
_ROLE = re.compile(
    r":(?:py:)?(?:func|class|meth|mod|data|attr|exc|obj|const):<code>(?P<tilde>~?)(?P<name>[\w.]+)</code>"
)


def _gallery():
    spec = importlib.util.spec_from_file_location("curvefield_docs_gen_gallery", _HERE / "gen_gallery.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def cross_references(html: str) -> str:
    """Sphinx roles rendered as text in ``html`` made optional autorefs (``~`` keeps the last name).

    A name that does not start with ``curvefield`` is taken relative to the package
    (``analysis.local_speed`` is ``curvefield.analysis.local_speed``).
    """

    def ref(m: re.Match) -> str:
        name = m.group("name")
        title = name.rsplit(".", 1)[-1] if m.group("tilde") else name
        ident = name if name == "curvefield" or name.startswith("curvefield.") else f"curvefield.{name}"
        return f'<autoref identifier="{escape(ident)}" optional><code>{escape(title)}</code></autoref>'

    return _ROLE.sub(ref, html)


def on_page_markdown(markdown, page, config, files):
    gallery = _gallery()
    if page.file.src_uri != gallery.GALLERY_PAGE:
        return markdown
    return gallery.embed(markdown, Path(config["docs_dir"]) / gallery.GALLERY_DIR)


def on_page_content(html, page, config, files):
    return cross_references(html)
