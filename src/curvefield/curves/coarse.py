"""The coarse samples of a curve at ``t``: the first stage of the closest point (Sec. VI-A).

Both engines read them from here: the numpy kernel (:mod:`curvefield.projection`) and
the compiled kernels (:mod:`curvefield._compiled`), which therefore see the same
samples, spacing and scale.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .base import Curve

__all__ = ["coarse_geometry", "measure_coarse"]


def coarse_geometry(curve: Curve, t: float) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Coarse samples, their spacing, and the scale used by tolerances.

    Memoized on static curves (a pure cache: the value never changes), and for the
    last time asked on moving ones.
    """
    if curve.is_static:
        memo = curve.__dict__.get("_coarse_geometry_memo")
        if memo is None:
            memo = measure_coarse(curve, t)
            curve.__dict__["_coarse_geometry_memo"] = memo
        return memo
    # A moving curve: one query asks for the same time several times (projection,
    # tangent check, ties); keep the last time's value (a pure cache, no reference cycle).
    last = curve.__dict__.get("_coarse_geometry_last")
    if last is not None and last[0] == t:
        return last[1]
    memo = measure_coarse(curve, t)
    curve.__dict__["_coarse_geometry_last"] = (t, memo)
    return memo


def measure_coarse(curve: Curve, t: float) -> tuple[np.ndarray, np.ndarray, float, float]:
    """The coarse samples, the largest step between them and the curve's size: the largest
    extent along an axis, on a torus of the samples joined through the nearest replicas
    (a curve given in wrapped coordinates across a seam is as small as it is)."""
    grid, pts = curve._coarse(t)
    if curve.closed:
        steps = curve.difference(np.roll(pts, -1, axis=0), pts)
    else:
        steps = curve.difference(pts[1:], pts[:-1])
    spacing = float(np.max(np.linalg.norm(steps, axis=-1)))
    if curve.periods is None:
        path = pts
    else:
        path = pts[0] + np.concatenate([np.zeros((1, curve.dim)), np.cumsum(steps[: pts.shape[0] - 1], axis=0)])
    scale = float(np.max(np.ptp(path, axis=0)))
    return grid, pts, spacing, max(scale, spacing)
