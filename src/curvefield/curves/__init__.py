"""Curves ``r(s, t)``: given by a formula, by points, or from the paper's library."""

from .base import Curve, wrap_difference
from .library import circle, deforming_saddle, ellipse, figure_eight, letter, segment, trefoil
from .parametric import ParametricCurve
from .sampled import SampledCurve

__all__ = [
    "Curve",
    "ParametricCurve",
    "SampledCurve",
    "wrap_difference",
    "figure_eight",
    "deforming_saddle",
    "trefoil",
    "circle",
    "ellipse",
    "segment",
    "letter",
]
