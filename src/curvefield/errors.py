"""Exceptions raised by curvefield.

Every exception subclasses :class:`ValueError` (or :class:`TypeError` for a wrong
type), so ``except ValueError`` catches all bad input. Messages name the argument,
what was expected and what was given.
"""

from __future__ import annotations

__all__ = ["CurveEvaluationError", "DegenerateCurveError", "AssumptionError"]


class CurveEvaluationError(ValueError):
    """A user's curve function returned an array of the wrong shape or non-finite values."""


class DegenerateCurveError(ValueError):
    """A curve without a usable geometry: zero length, repeated points, vanishing tangent."""


class AssumptionError(ValueError):
    """A hypothesis of the paper does not hold for the given data.

    Raised for instance when the curve moves faster than the robot (Assumption 3,
    eq. 8: the feedforward term reaches ``v_r`` and eq. 24 has no real root) or when
    the disturbance bound is too large for a tube to exist (Assumption 5).
    """
