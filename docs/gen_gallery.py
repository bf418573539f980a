"""The gallery's figures: copy the reproduced PNGs into docs/gallery/, and embed those present.

The site builds without any figure: ``docs/gallery.md`` lists every figure of
``curvefield reproduce`` with the command that makes it, and a marker
``<!-- gallery:NAME.png -->`` per figure. To show the figures::

    curvefield reproduce --out reproduction          # or --quick, or --only ...
    python docs/gen_gallery.py reproduction          # copies reproduction/*.png to docs/gallery/
    mkdocs build

While the gallery page is built, the site's hook (``docs/hooks.py``) calls :func:`embed`:
each marker whose figure is in ``docs/gallery/`` becomes an image, the others stay
invisible comments, so ``mkdocs build --strict`` passes with or without the figures (no
link to a missing file).
"""

from __future__ import annotations

import argparse
import re
import shutil
import sys
from pathlib import Path

GALLERY_PAGE = "gallery.md"
GALLERY_DIR = "gallery"  # inside docs/
_MARKER = re.compile(r"<!-- gallery:(?P<name>[\w.-]+\.png) -->")


def copy_figures(source, dest) -> list[Path]:
    """Copy ``source/*.png`` into ``dest`` (created), replacing the PNGs already there.

    Raises
    ------
    FileNotFoundError
        ``source`` holds no PNG file (missing, or empty): nothing to show.
    """
    source, dest = Path(source), Path(dest)
    figures = sorted(source.glob("*.png")) if source.is_dir() else []
    if not figures:
        raise FileNotFoundError(f"no PNG file in {source}: run `curvefield reproduce --out {source}` first")
    dest.mkdir(parents=True, exist_ok=True)
    for old in dest.glob("*.png"):  # a figure no longer made must not linger
        old.unlink()
    return [Path(shutil.copy2(f, dest / f.name)) for f in figures]


def embed(markdown: str, gallery_dir) -> str:
    """``markdown`` with each ``<!-- gallery:NAME.png -->`` whose file is in ``gallery_dir`` made an image."""
    gallery_dir = Path(gallery_dir)

    def image(m: re.Match) -> str:
        name = m.group("name")
        if (gallery_dir / name).is_file():
            return f"![{name}]({GALLERY_DIR}/{name})"
        return m.group(0)

    return _MARKER.sub(image, markdown)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description="Copy the PNGs of `curvefield reproduce` into docs/gallery/.")
    parser.add_argument("source", nargs="?", default="reproduction",
                        help="the folder of `curvefield reproduce --out` (default: ./reproduction)")
    parser.add_argument("--dest", default=str(Path(__file__).resolve().parent / GALLERY_DIR),
                        help="where the site reads them (default: docs/gallery)")
    args = parser.parse_args(argv)
    try:
        copied = copy_figures(args.source, args.dest)
    except FileNotFoundError as exc:
        print(f"gen_gallery: {exc}", file=sys.stderr)
        return 1
    print(f"copied {len(copied)} figures into {args.dest}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
