"""Argument types shared by the command line's subcommands (argparse ``type=`` callables)."""

from __future__ import annotations

import argparse

__all__ = ["nonnegative_int", "positive_int"]


def nonnegative_int(text: str) -> int:
    """An integer >= 0, or argparse's usage error saying what was expected."""
    return _int_at_least(text, 0)


def positive_int(text: str) -> int:
    """An integer >= 1, or argparse's usage error saying what was expected."""
    return _int_at_least(text, 1)


def _int_at_least(text: str, low: int) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= {low}, got {text!r}") from None
    if v < low:
        raise argparse.ArgumentTypeError(f"expected an integer >= {low}, got {v}")
    return v
