"""Curves ``r(s, t)``: given by a function, by formulas as text, by points, in a curve file,
or from the paper's library."""

from .base import Curve, wrap_difference
from .files import CurveFileError, dump_curve, load_curve
from .formula import FormulaCurve, FormulaError, from_formulas
from .library import circle, deforming_saddle, ellipse, figure_eight, letter, segment, trefoil
from .parametric import ParametricCurve
from .sampled import SampledCurve

__all__ = [
    "from_formulas",
    "FormulaCurve",
    "FormulaError",
    "load_curve",
    "dump_curve",
    "CurveFileError",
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
