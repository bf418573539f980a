"""``field(x, t)`` for one point against the general path, for curves only Python evaluates.

The one-point call of a user's curve (``curvefield._one_point``) is the numpy path's
algorithm on Python floats. Its reference is independent of it: the same field computed
by the batch path (``VectorField.evaluate`` on all the points at once, arrays of many
rows), which evaluates the curve at the refined closest point itself where the one-point
call extrapolates ``r`` and ``r'`` from the last Newton iterate. Tolerances: the
closest point is refined to ``|delta s| <= 1e-12 (s1 - s0)``, so the two agree to ~1e-12
in units of ``v_r``.
"""

from __future__ import annotations

import numpy as np
import pytest

from curvefield import (
    ArctanGain,
    AssumptionError,
    CurveEvaluationError,
    CustomGain,
    DegenerateCurveError,
    ParametricCurve,
    RationalGain,
    VectorField,
)
from curvefield._one_point import PythonOnePoint
from curvefield.bench import SADDLE_T, user_saddle
from curvefield.curves import letter

TWO_PI = 2.0 * np.pi


def _wavy_open():
    """An open planar curve, static, no derivatives given (central differences)."""
    return ParametricCurve(lambda s, t: np.stack([s, np.sin(s)], axis=-1), (0.0, 3.0), closed=False)


def _moving_without_dr_dt():
    """A closed curve translating and breathing, dr/dt by central differences."""
    def r(s, t):
        a = 2.0 + 0.3 * np.sin(0.7 * t)
        return np.stack([a * np.cos(s) + 0.2 * t, np.sin(s) + 0.1 * np.cos(3.0 * s)], axis=-1)
    return ParametricCurve(r, (0.0, TWO_PI), closed=True)


def _torus_winding():
    """A closed curve on the cylinder R/(2 pi) x R that winds once around it."""
    def r(s, t):
        return np.stack([s, 0.5 * np.sin(2.0 * s) + 0.3 * np.cos(t)], axis=-1)
    return ParametricCurve(r, (0.0, TWO_PI), closed=True, periods=(TWO_PI, None))


# Where r' is a central difference (step cbrt(eps) (s1 - s0): ~1e-10 relative, mostly
# rounding noise), r'(s*) itself differs between the two paths by that much: the one-point
# call takes it at the last Newton iterate, the batch path at s* again.
FD = 1e-9

CASES = {
    "saddle": (lambda: VectorField(user_saddle(), v_r=2.1, gain=ArctanGain(1.8)),
               lambda g: g.uniform(-10, 10, (300, 3)) + [0, 0, 5], SADDLE_T, 1e-12),
    "open, static, FD": (lambda: VectorField(_wavy_open(), v_r=1.0, gain=RationalGain(0.7), reverse=True),
                         lambda g: g.uniform([0.3, -0.3], [2.7, 1.8], (300, 2)), 0.0, FD),
    "moving, FD dr/dt, unnormalized": (
        lambda: VectorField(_moving_without_dr_dt(), v_r=3.0, gain=ArctanGain(2.0), normalized=False),
        lambda g: g.uniform(-4, 4, (300, 2)), 1.3, FD),
    "torus": (lambda: VectorField(_torus_winding(), v_r=2.0, gain=CustomGain(lambda d: np.tanh(d))),
              lambda g: g.uniform([-10, -3], [10, 3], (300, 2)), 0.4, FD),
}


@pytest.mark.parametrize("name", list(CASES))
def test_one_point_call_equals_the_batch_path(name):
    make, points, t, tol = CASES[name]
    field = make()
    X = points(np.random.default_rng(1))
    reference = field.evaluate(X, t).psi
    ours = np.array([field(x, t) for x in X])
    np.testing.assert_allclose(ours, reference, rtol=0, atol=tol * field.v_r)
    # The one-point call did the work: it declines only rare points (several candidates,
    # an endpoint, a bracket without a sign change).
    one = field._one_point
    if one.__class__ is PythonOnePoint:
        answered = sum(one(x, t) is not None for x in X)
        assert answered >= 0.8 * len(X)


def test_declined_points_get_the_general_answer():
    """Points on the singular set and at the ends: the general path decides (and flags)."""
    circle = ParametricCurve(lambda s, t: np.stack([2 * np.cos(s), 2 * np.sin(s)], -1), (0.0, TWO_PI),
                             closed=True)
    field = VectorField(circle, v_r=1.0, gain=ArctanGain(1.0))
    centre = np.zeros(2)
    field(np.array([3.0, 0.0]), 0.0)
    assert isinstance(field._one_point, PythonOnePoint)
    assert field._one_point(centre, 0.0) is None  # the whole circle is equally close
    np.testing.assert_array_equal(field(centre, 0.0), field.evaluate(centre[None], 0.0).psi[0])
    # On an ellipse's medial axis (the major axis between the centres of curvature), two
    # closest points: several candidates.
    ellipse = ParametricCurve(lambda s, t: np.stack([3 * np.cos(s), np.sin(s)], -1), (0.0, TWO_PI), closed=True)
    field = VectorField(ellipse, v_r=1.0, gain=ArctanGain(1.0))
    x = np.array([1.0, 0.0])
    field(np.array([5.0, 0.0]), 0.0)
    assert field._one_point(x, 0.0) is None
    assert field._one_point(np.array([1.0, 1e-9]), 0.0) is None
    np.testing.assert_allclose(field(x, 0.0), field.evaluate(x[None], 0.0).psi[0], atol=1e-12)
    # Beyond the end of an open curve: the endpoint is the closest point.
    field = VectorField(_wavy_open(), v_r=1.0, gain=ArctanGain(1.0))
    x = np.array([4.0, 0.5])
    field(np.array([1.0, 0.0]), 0.0)
    assert field._one_point(x, 0.0) is None
    np.testing.assert_allclose(field(x, 0.0), field.evaluate(x[None], 0.0).psi[0], atol=1e-12)


def test_errors_are_the_general_paths():
    def r(s, t):
        out = np.stack([np.cos(s), np.sin(s)], axis=-1)
        # NaN only between two coarse samples (spacing 2 pi / 1000): met by the refinement
        return np.where((np.abs(s - 1.0) < 1e-4)[:, None], np.nan, out)
    field = VectorField(ParametricCurve(r, (0.0, TWO_PI), closed=True, static=True), v_r=1.0, gain=ArctanGain(1.0))
    field(np.array([2.0, 0.0]), 0.0)
    with pytest.raises(CurveEvaluationError, match="non-finite"):
        field(np.array([1.5 * np.cos(1.0), 1.5 * np.sin(1.0)]), 0.0)
    # A cusp: r'(pi/2) = 0, where the traversal direction is undefined.
    cusp = ParametricCurve(lambda s, t: np.stack([np.cos(s) ** 3, np.sin(s) ** 3], -1), (0.0, TWO_PI),
                           closed=True, dr_ds=lambda s, t: np.stack(
                               [-3 * np.cos(s) ** 2 * np.sin(s), 3 * np.sin(s) ** 2 * np.cos(s)], -1), samples=1000)
    field = VectorField(cusp, v_r=1.0, gain=ArctanGain(1.0))
    field(np.array([0.6, 0.6]), 0.0)  # closest to s = pi/4, between the cusps
    with pytest.raises(DegenerateCurveError, match="tangent vanishes"):
        field(np.array([0.0, 1.5]), 0.0)


def test_a_curve_faster_than_the_robot():
    """Assumption 3 fails: the same error, or with 'saturate' the same saturated field."""
    def r(s, t):
        return np.stack([np.cos(s) + 5.0 * t, np.sin(s)], axis=-1)
    curve = ParametricCurve(r, (0.0, TWO_PI), closed=True, dr_dt=lambda s, t: np.tile([5.0, 0.0], (s.shape[0], 1)))
    x = np.array([1.5, 0.0])  # the closest point moves across the tangent at 5 > v_r
    field = VectorField(curve, v_r=1.0, gain=ArctanGain(1.0))
    field(np.array([0.0, 1.5]), 0.0)  # moving along its tangent there: Assumption 3 holds
    with pytest.raises(AssumptionError, match="too fast"):
        field(x, 0.0)
    field = VectorField(curve, v_r=1.0, gain=ArctanGain(1.0), on_fast_curve="saturate")
    for _ in range(2):  # the second call is offered to the one-point call first
        np.testing.assert_allclose(field(x, 0.0), field.evaluate(x[None], 0.0).psi[0], atol=1e-14)


def test_compiled_curves_keep_their_own_one_point_call():
    field = VectorField(letter("U"), v_r=1.0, gain=ArctanGain(1.0))
    x = np.array([0.3, -6.0])
    np.testing.assert_allclose(field(x), field.evaluate(x[None]).psi[0], atol=1e-12)
    from curvefield import _compiled
    if _compiled.available():
        assert not isinstance(field._one_point, PythonOnePoint)
    # A setting changed: the one-point call is made again with it.
    field.v_r = 2.0
    np.testing.assert_allclose(field(x), field.evaluate(x[None]).psi[0], atol=1e-12)
    assert abs(np.linalg.norm(field(x)) - 2.0) < 1e-12
