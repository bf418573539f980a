"""Tests of the curve objects (Sec. II, Def. 3, Sec. VI-A, eqs. 54, 55, 57, Appendix eqs. 60-62).

Every expected value is recomputed here from the paper's formulas or from an independent
numerical computation (own central differences, a priori spline error bounds); nothing is
copied from the library's own output.
"""

from __future__ import annotations

import numpy as np
import pytest

from curvefield import CurveEvaluationError, DegenerateCurveError, ParametricCurve, SampledCurve
from curvefield.curves import (
    circle,
    deforming_saddle,
    ellipse,
    figure_eight,
    letter,
    segment,
    trefoil,
    wrap_difference,
)

TWO_PI = 2.0 * np.pi
EPS = np.finfo(float).eps
RNG_SEED = 20220613


# --------------------------------------------------------------------------------------
# Independent re-implementations of the paper's curves
# --------------------------------------------------------------------------------------

def eq54(s, c1=6.0, c2=3.0, c3=1.0, h0=5.0):
    """Figure-eight, eq. (54)."""
    s = np.asarray(s, float)
    return np.stack([c1 * np.cos(s), c2 * np.sin(2 * s), h0 + c3 * np.sin(s)], axis=-1)


def rot_z(theta):
    """R_z(theta): rotation by theta radians about the z axis."""
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def eq55(s, t, c1=5.0, c2=5.0, c3=3.5, w1=0.05, w2=0.025, h0=7.0):
    """Deforming saddle, eq. (55): R_z(w1 t) [c1 cos s, c2 sin s, h0 + c3 cos(w2 t) cos(s)^2]."""
    s = np.asarray(s, float)
    body = np.stack([c1 * np.cos(s), c2 * np.sin(s), h0 + c3 * np.cos(w2 * t) * np.cos(s) ** 2], axis=-1)
    return body @ rot_z(w1 * t).T


def eq57(s):
    """Knot-like curve, eq. (57)."""
    s = np.asarray(s, float)
    return np.stack([np.sin(s) + 2 * np.sin(2 * s), np.cos(s) - 2 * np.cos(2 * s), -np.sin(3 * s)], axis=-1)


def central_diff(f, s, h):
    """Own first central difference of f at s (f vectorized in s)."""
    return (f(s + h) - f(s - h)) / (2.0 * h)


# A wiggly closed planar curve and its exact derivatives (for finite-difference checks).
def wiggly(s, t=0.0):
    return np.stack([2.0 * np.cos(s), np.sin(s) + 0.3 * np.sin(3 * s)], axis=-1)


def wiggly_s(s, t=0.0):
    return np.stack([-2.0 * np.sin(s), np.cos(s) + 0.9 * np.cos(3 * s)], axis=-1)


def wiggly_ss(s, t=0.0):
    return np.stack([-2.0 * np.cos(s), -np.sin(s) - 2.7 * np.sin(3 * s)], axis=-1)


# Max norms of the derivatives of ``wiggly`` (bounds from the coefficients, |.|_2 <= sum).
WIGGLY_M0 = np.hypot(2.0, 1.3)  # |r| <= sqrt(2^2 + (1 + 0.3)^2)
WIGGLY_M3 = np.hypot(2.0, 1.0 + 0.3 * 27)  # |r'''|
WIGGLY_M4 = np.hypot(2.0, 1.0 + 0.3 * 81)  # |r''''|


def circle_points(m, radius=1.0, centre=(0.0, 0.0), phase=0.0):
    th = phase + TWO_PI * np.arange(m) / m
    return np.asarray(centre) + radius * np.stack([np.cos(th), np.sin(th)], axis=-1)


def helix4(s, t=0.0):
    """A closed curve in R^4 (any dimension n >= 2 must work)."""
    return np.stack([np.cos(s), np.sin(s), 0.5 * np.cos(2 * s), 0.25 * np.sin(3 * s)], axis=-1)


def moving_circle_pts(t):
    """A translating circle given as 100 + int(t) points (the count changes with t)."""
    return circle_points(100 + int(t), radius=2.0, centre=(t, 0.5 * t))


# Module-level curves: built once.
ELLIPSE = ellipse(3.0, 1.5, (0.5, -1.0))
FIG8 = figure_eight()
SADDLE = deforming_saddle()
TREFOIL = trefoil()
HELIX4 = ParametricCurve(helix4, (0.0, TWO_PI))
SAMPLED_CIRCLE = SampledCurve(circle_points(200, radius=1.5, centre=(0.3, -0.2)))
MOVING_SAMPLED = SampledCurve(moving_circle_pts)
OPEN_SAMPLED = SampledCurve.from_waypoints([[0, 0], [1, 2], [3, 1], [4, 3], [6, 0]], closed=False)

SHAPE_CURVES = {
    "ellipse": ELLIPSE,
    "figure_eight": FIG8,
    "deforming_saddle": SADDLE,
    "helix4": HELIX4,
    "segment": segment([0.0, 1.0, 2.0], [1.0, -1.0, 0.5]),
    "sampled_circle": SAMPLED_CIRCLE,
    "open_sampled": OPEN_SAMPLED,
    "moving_sampled": MOVING_SAMPLED,
}


# --------------------------------------------------------------------------------------
# Shape rule: evaluate(s, t) -> s.shape + (n,), batch == loop
# --------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", sorted(SHAPE_CURVES))
def test_shape_rule_for_every_method(name):
    c = SHAPE_CURVES[name]
    s0, s1 = c.s_range
    methods = [c.evaluate, c.derivative, c.second_derivative, c.unit_tangent]
    if c.has_time_parametrization:
        methods.append(c.time_derivative)
    rng = np.random.default_rng(RNG_SEED)
    for shape in [(), (1,), (7,), (3, 4), (2, 1, 3)]:
        s = rng.uniform(s0, s1, size=shape)
        for f in methods:
            out = f(s, 2.5)
            assert out.shape == shape + (c.dim,), (f.__name__, shape)
            assert np.all(np.isfinite(out))
    # A Python float and a 0-d array give shape (n,), never squeezed further.
    assert c.evaluate(0.25 * (s0 + s1)).shape == (c.dim,)
    assert c.evaluate(np.array(0.25 * (s0 + s1))).shape == (c.dim,)
    assert c.evaluate(np.zeros((0,)) + s0).shape == (0, c.dim)


@pytest.mark.parametrize("name", sorted(SHAPE_CURVES))
def test_evaluate_batch_equals_loop(name):
    c = SHAPE_CURVES[name]
    s = np.random.default_rng(1).uniform(*c.s_range, size=(4, 5))
    batch = c.evaluate(s, 1.5)
    dbatch = c.derivative(s, 1.5)
    for idx in np.ndindex(s.shape):
        # Each point depends only on its own s: pointwise evaluation is the same arithmetic.
        tol = 1e-14 * (1 + np.abs(batch[idx]).max() + np.abs(dbatch[idx]).max())  # a few ulps
        np.testing.assert_allclose(batch[idx], c.evaluate(s[idx], 1.5), rtol=0, atol=tol)
        np.testing.assert_allclose(dbatch[idx], c.derivative(s[idx], 1.5), rtol=0, atol=tol)


@pytest.mark.parametrize("name", ["ellipse", "figure_eight", "helix4", "sampled_circle", "open_sampled"])
def test_unit_tangent_is_normalized_derivative(name):
    """Def. 3 with a non arc-length parametrization: T = r' / |r'|, |T| = 1."""
    c = SHAPE_CURVES[name]
    s = np.linspace(*c.s_range, 101)
    d = c.derivative(s)
    T = c.unit_tangent(s)
    # Normalization is a division by a norm: a few ulps.
    np.testing.assert_allclose(np.linalg.norm(T, axis=-1), 1.0, rtol=0, atol=4 * EPS)
    np.testing.assert_allclose(T, d / np.linalg.norm(d, axis=-1, keepdims=True), rtol=0, atol=4 * EPS)


# --------------------------------------------------------------------------------------
# ParametricCurve: finite-difference derivatives, static detection, closure, torus
# --------------------------------------------------------------------------------------

FD_WIGGLY = ParametricCurve(wiggly, (0.0, TWO_PI))
FD_WIGGLY_WITH_S = ParametricCurve(wiggly, (0.0, TWO_PI), dr_ds=wiggly_s)
S_DENSE = np.linspace(0.0, TWO_PI, 1001)


def test_fd_first_derivative_accuracy():
    """dr/ds by central differences with step h = cbrt(eps) (s1 - s0) (docstring).

    Error of a central difference: truncation h^2/6 max|r'''| plus rounding eps max|r| / h.
    For this curve that is ~2e-9 absolute (~1e-9 relative to max|r'|); for a unit circle it
    is (2 pi)^2 eps^(2/3) / 6 = 2.4e-10, the docstring's "about 1e-10 relative".
    """
    h = np.cbrt(EPS) * TWO_PI
    bound = h**2 / 6 * WIGGLY_M3 + 2 * EPS * WIGGLY_M0 / h
    err = np.abs(FD_WIGGLY.derivative(S_DENSE) - wiggly_s(S_DENSE)).max()
    assert err <= bound
    # Unit circle: the docstring's ~1e-10 relative (truncation (2 pi)^2 eps^(2/3)/6 = 2.4e-10, rounding 6e-12).
    circ = ParametricCurve(lambda s, t: np.stack([np.cos(s), np.sin(s)], -1), (0.0, TWO_PI))
    exact = np.stack([-np.sin(S_DENSE), np.cos(S_DENSE)], -1)
    assert np.abs(circ.derivative(S_DENSE) - exact).max() <= 2.5e-10 + 2 * EPS / h


def test_fd_second_derivative_truncation_bound():
    """d2r/ds2 by second central differences, step h = eps^(1/4) (s1 - s0).

    Error: truncation h^2/12 max|r''''| plus rounding 4 eps max|r| / h^2. With dr_ds given,
    it is a first difference of r' with the same h: h^2/6 max|r''''| + eps max|r'| / h.
    """
    h = EPS**0.25 * TWO_PI
    bound = h**2 / 12 * WIGGLY_M4 + 4 * EPS * WIGGLY_M0 / h**2
    assert np.abs(FD_WIGGLY.second_derivative(S_DENSE) - wiggly_ss(S_DENSE)).max() <= bound
    bound_s = h**2 / 6 * WIGGLY_M4 + 2 * EPS * np.hypot(2.0, 1.9) / h  # max|r'| <= hypot(2, 1 + 0.9)
    assert np.abs(FD_WIGGLY_WITH_S.second_derivative(S_DENSE) - wiggly_ss(S_DENSE)).max() <= bound_s
    # The analytic first derivative is used as given.
    np.testing.assert_array_equal(FD_WIGGLY_WITH_S.derivative(S_DENSE), wiggly_s(S_DENSE))


def test_fd_second_derivative_documented_accuracy():
    circ = ParametricCurve(lambda s, t: np.stack([np.cos(s), np.sin(s)], -1), (0.0, TWO_PI))
    exact = -np.stack([np.cos(S_DENSE), np.sin(S_DENSE)], -1)
    # Documented "about 1e-7" for d2r/ds2: allow 1e-6 (one order of magnitude) relative to max|r''| = 1.
    assert np.abs(circ.second_derivative(S_DENSE) - exact).max() <= 1e-6


def test_fd_time_derivative_accuracy():
    """dr/dt by central differences with step k = 2^-17 s (cbrt(eps) to a power of two, absolute in t).

    r(s, t) = [cos s + sin(0.3 t), sin s + 0.5 t]: dr/dt = [0.3 cos(0.3 t), 0.5]; truncation
    k^2/6 max|r_ttt| (= 0.027) plus rounding eps max|r| / k.
    """
    c = ParametricCurve(lambda s, t: np.stack([np.cos(s) + np.sin(0.3 * t), np.sin(s) + 0.5 * t], -1),
                        (0.0, TWO_PI))
    assert not c.is_static
    for t in [0.0, 3.7, -12.0, 1000.0]:
        k = 2.0**-17
        exact = np.broadcast_to([0.3 * np.cos(0.3 * t), 0.5], (S_DENSE.size, 2))
        bound = k**2 / 6 * 0.027 + 4 * EPS * (2.0 + 0.5 * abs(t)) / k
        assert np.abs(c.time_derivative(S_DENSE, t) - exact).max() <= bound, t


def test_static_detection():
    """A function that ignores t is static (dr/dt = 0); one that uses t is not."""
    still = ParametricCurve(lambda s, t: np.stack([np.cos(s), np.sin(s)], -1), (0.0, TWO_PI))
    moving = ParametricCurve(lambda s, t: np.stack([np.cos(s) + 0.01 * t, np.sin(s)], -1), (0.0, TWO_PI))
    slow = ParametricCurve(lambda s, t: np.stack([np.cos(s), np.sin(s) * (1 + 1e-9 * np.sin(t))], -1),
                           (0.0, TWO_PI))
    assert still.is_static is True
    assert moving.is_static is False
    assert slow.is_static is False
    np.testing.assert_array_equal(still.time_derivative(S_DENSE, 4.0), 0.0)
    # The moving circle translates with velocity (0.01, 0): no truncation error for a linear-in-t
    # function, rounding eps |r| / k ~ 4e-11 with k = cbrt(eps) max(1, t) (4 here) -> 1e-9.
    np.testing.assert_allclose(moving.time_derivative(S_DENSE, 4.0), np.broadcast_to([0.01, 0.0], (S_DENSE.size, 2)),
                               rtol=0, atol=1e-9)
    # The override is honoured.
    assert ParametricCurve(lambda s, t: np.stack([np.cos(s), np.sin(s)], -1), static=False).is_static is False
    for c in (FIG8, TREFOIL, ELLIPSE):
        assert c.is_static is True
    assert SADDLE.is_static is False


def test_parametric_curve_any_dimension_and_s_range():
    """n = 4 and a parameter interval not starting at 0; closed curves wrap s."""
    c = ParametricCurve(helix4, (-np.pi, np.pi))
    assert c.dim == 4 and c.closed and c.s_range == (-np.pi, np.pi)
    s = np.linspace(-np.pi, np.pi, 33)
    np.testing.assert_allclose(c.evaluate(s), helix4(s), rtol=0, atol=1e-15)  # the user's own function: exact
    w = c.wrap_s(np.array([-np.pi - 0.5, np.pi, 3 * np.pi + 0.25]))
    np.testing.assert_allclose(w, [np.pi - 0.5, -np.pi, -np.pi + 0.25], rtol=0, atol=1e-14)  # mod rounding of |s| <= 10
    op = ParametricCurve(lambda s, t: np.stack([s, s**2], -1), (0.0, 2.0), closed=False)
    np.testing.assert_array_equal(op.wrap_s(np.array([-1.0, 0.5, 7.0])), [0.0, 0.5, 2.0])


def test_torus_closed_curve_is_accepted_only_with_periods():
    """Appendix: r(2 pi) = r(0) + (2 pi, 0) is closed on the torus, not in R^2."""
    f = lambda s, t: np.stack([s, np.sin(s)], -1)  # noqa: E731
    c = ParametricCurve(f, (0.0, TWO_PI), closed=True, periods=(TWO_PI, TWO_PI))
    assert c.periods == (TWO_PI, TWO_PI) and c.closed
    c2 = ParametricCurve(f, (0.0, TWO_PI), closed=True, periods=(TWO_PI, None))
    assert c2.periods == (TWO_PI, None)
    with pytest.raises(DegenerateCurveError, match="closed"):
        ParametricCurve(f, (0.0, TWO_PI), closed=True)
    with pytest.raises(DegenerateCurveError, match="closed"):
        ParametricCurve(f, (0.0, TWO_PI), closed=True, periods=(None, TWO_PI))
    # difference() takes the nearest replica (eq. 63).
    d = c.difference(np.array([[6.0, 0.0]]), np.array([[0.5, 6.0]]))
    np.testing.assert_allclose(d, [[5.5 - TWO_PI, -6.0 + TWO_PI]], rtol=0, atol=1e-15)  # one subtraction of ~6


def wrap_reference(theta, T):
    """Eq. (60)/(62) written out: the representative theta - k* T of smallest magnitude."""
    rem = theta - T * np.floor(theta / T)
    return np.where(rem <= T / 2, rem, rem - T)


def test_wrap_difference_matches_eqs_60_62():
    rng = np.random.default_rng(3)
    diff = rng.uniform(-50, 50, size=(500, 3))
    T = (TWO_PI, None, 3.0)
    w = wrap_difference(diff, T)
    # |wrapped| is D_S of eq. (60); the wrapped value differs from the input by k T, k integer.
    for i, Ti in ((0, TWO_PI), (2, 3.0)):
        # floor/round of values ~50 / T: rounding ~ eps * 50 per term.
        np.testing.assert_allclose(np.abs(w[:, i]), np.abs(wrap_reference(diff[:, i], Ti)), rtol=0, atol=1e-13)
        k = (diff[:, i] - w[:, i]) / Ti
        np.testing.assert_allclose(k, np.round(k), rtol=0, atol=1e-12)
        assert np.all(np.abs(w[:, i]) <= Ti / 2 + 1e-13)
    np.testing.assert_array_equal(w[:, 1], diff[:, 1])  # a None period does not wrap
    np.testing.assert_array_equal(wrap_difference(diff, None), diff)
    assert w.shape == diff.shape


# --------------------------------------------------------------------------------------
# The paper's library curves, re-implemented independently
# --------------------------------------------------------------------------------------

S_RANDOM = np.random.default_rng(RNG_SEED).uniform(-1.0, TWO_PI + 1.0, 257)
H_FD = 1e-5  # own central-difference step for the derivative checks below


def fd_bound(M0, M3, h=H_FD):
    """Error of a central difference: truncation h^2/6 M3 plus rounding (2 eps M0 / h, doubled)."""
    return h**2 / 6 * M3 + 4 * EPS * M0 / h


def test_figure_eight_is_eq54():
    # Same formula, evaluated in a possibly different order: a few ulps of |r| <= 12.
    np.testing.assert_allclose(FIG8.evaluate(S_RANDOM), eq54(S_RANDOM), rtol=0, atol=1e-14)
    # dr/ds: |r| <= 6 + 3 + 6, |r'''| <= 6 + 8*3 + 1.
    np.testing.assert_allclose(FIG8.derivative(S_RANDOM), central_diff(eq54, S_RANDOM, H_FD),
                               rtol=0, atol=fd_bound(15.0, 31.0))
    # d2r/ds2 against central differences of the (now checked) dr/ds: |r'| <= 6+6+1, |r''''| <= 6+16*3+1.
    np.testing.assert_allclose(FIG8.second_derivative(S_RANDOM), central_diff(FIG8.derivative, S_RANDOM, H_FD),
                               rtol=0, atol=fd_bound(13.0, 55.0))
    # The paper's remark: it passes over (x1, x2) = (0, 0) at heights h0 + c3 and h0 - c3.
    # cos(pi/2) = 6e-17, not 0: a few ulps.
    np.testing.assert_allclose(FIG8.evaluate([np.pi / 2, 3 * np.pi / 2]), [[0, 0, 6.0], [0, 0, 4.0]],
                               rtol=0, atol=1e-14)
    custom = figure_eight(c1=2.0, c2=1.0, c3=0.5, h0=-1.0)
    # Same formula: a few ulps.
    np.testing.assert_allclose(custom.evaluate(S_RANDOM), eq54(S_RANDOM, 2.0, 1.0, 0.5, -1.0), rtol=0, atol=1e-14)
    assert FIG8.closed and FIG8.dim == 3 and FIG8.s_range == (0.0, TWO_PI)


@pytest.mark.parametrize("t", [0.0, 10.0, 37.5, 192.0])
def test_deforming_saddle_is_eq55(t):
    # Same formula, the rotation applied in another order: a few ulps of |r| <= 21.
    np.testing.assert_allclose(SADDLE.evaluate(S_RANDOM, t), eq55(S_RANDOM, t), rtol=0, atol=1e-13)
    # |r| <= 5 + 5 + 7 + 3.5; |r'''| <= 5 + 5 + 8 * 3.5.
    np.testing.assert_allclose(SADDLE.derivative(S_RANDOM, t),
                               central_diff(lambda s: eq55(s, t), S_RANDOM, H_FD), rtol=0, atol=fd_bound(21.0, 38.0))
    # |r'| <= 5 + 5 + 3.5, |r''''| <= 5 + 5 + 16 * 3.5 (s-derivatives of the checked dr/ds).
    np.testing.assert_allclose(SADDLE.second_derivative(S_RANDOM, t),
                               central_diff(lambda s: SADDLE.derivative(s, t), S_RANDOM, H_FD),
                               rtol=0, atol=fd_bound(14.0, 66.0))
    # dr/dt at fixed s by own central differences in t, step 1e-3: d^3/dt^3 of the rotation and of
    # cos(w2 t) are <= |r| w1^3 + c3 (w1 + w2)^3 ~ 3e-3; rounding 4 eps |r| / 1e-3 ~ 2e-11.
    k = 1e-3
    fd_t = (eq55(S_RANDOM, t + k) - eq55(S_RANDOM, t - k)) / (2 * k)
    np.testing.assert_allclose(SADDLE.time_derivative(S_RANDOM, t), fd_t, rtol=0,
                               atol=k**2 / 6 * 3e-3 + 4 * EPS * 21.0 / k)


def test_deforming_saddle_rotates_about_z():
    """At s = 0 the body point is [c1, 0, h0 + c3 cos(w2 t)]; R_z(w1 t) turns it counter-clockwise."""
    for t in [0.0, 10.0, 31.4]:
        th = 0.05 * t
        exact = [5 * np.cos(th), 5 * np.sin(th), 7 + 3.5 * np.cos(0.025 * t)]
        np.testing.assert_allclose(SADDLE.evaluate(0.0, t), exact, rtol=0, atol=1e-14)  # a few ulps of ~10
    custom = deforming_saddle(c1=2.0, c2=1.0, c3=0.5, omega1=0.3, omega2=0.2, h0=1.0)
    np.testing.assert_allclose(custom.evaluate(S_RANDOM, 4.0), eq55(S_RANDOM, 4.0, 2.0, 1.0, 0.5, 0.3, 0.2, 1.0),
                               rtol=0, atol=1e-14)  # a few ulps of |r| <= 3


def test_trefoil_is_eq57():
    np.testing.assert_allclose(TREFOIL.evaluate(S_RANDOM), eq57(S_RANDOM), rtol=0, atol=1e-14)  # a few ulps of ~3
    # |r| <= 1 + 2 + 1 + 2 + 1; |r'''| <= 1 + 16 + 1 + 16 + 27.
    np.testing.assert_allclose(TREFOIL.derivative(S_RANDOM), central_diff(eq57, S_RANDOM, H_FD),
                               rtol=0, atol=fd_bound(7.0, 61.0))
    # |r'| <= 1 + 4 + 1 + 4 + 3; |r''''| <= 1 + 32 + 1 + 32 + 81.
    np.testing.assert_allclose(TREFOIL.second_derivative(S_RANDOM), central_diff(TREFOIL.derivative, S_RANDOM, H_FD),
                               rtol=0, atol=fd_bound(13.0, 147.0))
    assert TREFOIL.closed and TREFOIL.dim == 3


def test_simple_shapes_formulas():
    s = S_RANDOM
    e = ellipse(3.0, 1.5, (0.5, -1.0, 2.0))
    exact = np.stack([0.5 + 3 * np.cos(s), -1.0 + 1.5 * np.sin(s), np.full_like(s, 2.0)], -1)
    np.testing.assert_allclose(e.evaluate(s), exact, rtol=0, atol=1e-14)  # a few ulps of ~4
    # |r| <= 3 + 1.5 + centre, |r'''| <= 3 + 1.5.
    np.testing.assert_allclose(e.derivative(s), central_diff(e.evaluate, s, H_FD), rtol=0, atol=fd_bound(7.0, 4.5))
    np.testing.assert_allclose(e.second_derivative(s), central_diff(e.derivative, s, H_FD), rtol=0,
                               atol=fd_bound(4.5, 4.5))  # |r'| <= 4.5, |r''''| <= 4.5
    c = circle(2.0, (1.0, 1.0))
    np.testing.assert_allclose(np.linalg.norm(c.evaluate(s) - [1.0, 1.0], axis=-1), 2.0, rtol=0, atol=1e-14)  # ulps
    sg = segment([1.0, 2.0], [4.0, -2.0])
    u = np.linspace(0.0, 1.0, 11)
    exact_sg = np.array([1.0, 2.0]) + u[:, None] * [3.0, -4.0]
    np.testing.assert_allclose(sg.evaluate(u), exact_sg, rtol=0, atol=1e-15)  # ~1 ulp of values <= 5
    np.testing.assert_allclose(sg.derivative(u), np.broadcast_to([3.0, -4.0], (11, 2)), rtol=0, atol=0)
    np.testing.assert_allclose(sg.second_derivative(u), 0.0, rtol=0, atol=0)
    assert not sg.closed and sg.s_range == (0.0, 1.0)


@pytest.mark.parametrize("ch", ["U", "F", "M", "G"])
def test_letters_are_closed_sampled_curves_with_1000_points(ch):
    c = letter(ch)
    assert isinstance(c, SampledCurve)
    assert c.closed and c.is_static and c.dim == 2
    pts = c.points
    assert pts.shape == (1000, 2)
    # The spline passes through its 1000 points at their chord parameters (interpolation; rounding only).
    chords = np.linalg.norm(np.diff(np.vstack([pts, pts[:1]]), axis=0), axis=-1)
    u = np.concatenate([[0.0], np.cumsum(chords)[:-1]]) / chords.sum()
    np.testing.assert_allclose(c.evaluate(u), pts, rtol=0, atol=1e-12)
    # Fits in the box [-5, 5]^2 of Fig. 4 (spline overshoot between points is tiny).
    assert np.all(np.abs(c.evaluate(np.linspace(0, 1, 5001))) <= 5.0 + 1e-3)


# --------------------------------------------------------------------------------------
# SampledCurve
# --------------------------------------------------------------------------------------

def test_sampled_circle_interpolation_error_is_h4():
    """A periodic cubic spline through m equally spaced points of a circle.

    The chords are equal, so the chord parameter u_k = k/m is that of the smooth
    f(u) = c + R [cos 2 pi u, sin 2 pi u], and the cubic spline error bound
    |s - f| <= 5/384 h^4 max|f''''| = 5/384 R (2 pi / m)^4 applies (Hall & Meyer 1976).
    """
    R, c = 1.5, np.array([0.3, -0.2])
    bound = 5 / 384 * R * (TWO_PI / 200) ** 4  # 1.9e-8
    u = np.linspace(0.0, 1.0, 100_001)
    rad = np.linalg.norm(SAMPLED_CIRCLE.evaluate(u) - c, axis=-1)
    assert np.abs(rad - R).max() <= bound
    # Pointwise against f(u) too (same bound).
    exact = c + R * np.stack([np.cos(TWO_PI * u), np.sin(TWO_PI * u)], -1)
    assert np.abs(SAMPLED_CIRCLE.evaluate(u) - exact).max() <= bound
    # The tangent converges one order lower: |s' - f'| <= 1/24 h^3 max|f''''| (again Hall & Meyer),
    # i.e. 1/24 (1/m)^3 R (2 pi)^4; normalizing by |f'| = 2 pi R at most doubles the relative error.
    T = SAMPLED_CIRCLE.unit_tangent(u)
    T_exact = np.stack([-np.sin(TWO_PI * u), np.cos(TWO_PI * u)], -1)
    assert np.abs(T - T_exact).max() <= 2 * (1 / 24) * (TWO_PI / 200) ** 3
    # Periodic spline: r, r' and r'' continuous across the seam u = 0 = 1.
    for f, tol in ((SAMPLED_CIRCLE.evaluate, 1e-14), (SAMPLED_CIRCLE.derivative, 1e-11),
                   (SAMPLED_CIRCLE.second_derivative, 1e-8)):
        # Tolerances: round-off of the spline's coefficients times the powers of the knot spacing 1/m.
        np.testing.assert_allclose(f(1.0 - 1e-15), f(0.0), rtol=0, atol=tol * max(1, np.abs(f(0.0)).max()))


def test_closed_sampled_curve_accepts_a_repeated_last_point():
    pts = circle_points(60, 2.0, (1.0, 0.0), phase=0.3)
    a = SampledCurve(pts)
    b = SampledCurve(np.vstack([pts, pts[:1]]))
    np.testing.assert_array_equal(b.points, a.points)
    # The nodes are rebuilt by summing the chords: at most m * eps * |p| of accumulated rounding.
    np.testing.assert_allclose(b.points, pts, rtol=0, atol=60 * EPS * 3.0)
    u = np.linspace(0.0, 1.0, 301)
    np.testing.assert_array_equal(a.evaluate(u), b.evaluate(u))
    np.testing.assert_array_equal(a.derivative(u), b.derivative(u))


# ----- near-duplicate points: merged or rejected, and a stable spline -----
CHORD_RATIO = 1e-3  # the shortest chord allowed, relative to its neighbours (curves.sampled.MIN_CHORD_RATIO)


def _move(a, b, m=20_001):
    """An upper bound of how far curve b is from curve a: max |r_a(u) - r_b(u)| over u."""
    u = np.linspace(0.0, 1.0, m)
    return float(np.max(np.linalg.norm(a.evaluate(u) - b.evaluate(u), axis=-1)))


def _perturbed(points, size, seed):
    """The points moved by random vectors of norm <= 1e-9 of the curve's size."""
    rng = np.random.default_rng(seed)
    e = rng.normal(size=points.shape)
    e *= (1e-9 * size * rng.uniform(0.0, 1.0, (points.shape[0], 1))) / np.linalg.norm(e, axis=-1, keepdims=True)
    return points + e


@pytest.mark.parametrize("gap", [1e-10, 3.6e-10, 1e-12])
def test_closing_point_near_the_first_is_merged(gap):
    """A closing point 3.6e-10 from the first of a radius-2 circle used to bend it by 9e-3
    (the command off by 0.03): it is the first point again, and is dropped."""
    from curvefield import ArctanGain, VectorField

    pts = circle_points(100, 2.0)
    plain = SampledCurve(pts)
    for direction in ([1.0, 0.0], [0.0, 1.0], [-0.6, 0.8]):  # radial, tangential, oblique
        closing = SampledCurve(np.vstack([pts, pts[:1] + gap * np.array(direction)]))
        np.testing.assert_array_equal(closing.points, plain.points)
        assert _move(plain, closing) == 0.0
    X = np.random.default_rng(4).uniform(-3.0, 3.0, (200, 2))
    f0, f1 = (VectorField(c, 1.0, ArctanGain(1.0)) for c in (plain, closing))
    np.testing.assert_array_equal(f1(X), f0(X))


def test_consecutive_points_closer_than_the_tolerance_are_rejected_naming_them():
    pts = circle_points(100, 2.0)
    twin = np.vstack([pts[:6], pts[5:6] + [1e-10, 0.0], pts[6:]])
    with pytest.raises(DegenerateCurveError, match=r"points\[5\] and points\[6\] are 1e-10 apart"):
        SampledCurve(twin)
    with pytest.raises(DegenerateCurveError, match=r"points\[5\] and points\[6\]"):
        SampledCurve(twin, closed=False)


@pytest.mark.parametrize("closed", [True, False])
def test_a_chord_too_short_for_the_spline_is_rejected_naming_its_points(closed):
    """A chord d next to one h: the spline turns to the chord's direction, and the curve's
    sensitivity to the points grows like h / d; below CHORD_RATIO h it is an error."""
    from curvefield.curves import sampled

    assert sampled.MIN_CHORD_RATIO == CHORD_RATIO
    pts = circle_points(60, 2.0)
    h = float(np.linalg.norm(pts[1] - pts[0]))
    radial = pts[10] / np.linalg.norm(pts[10])
    for ratio, ok in ((0.5 * CHORD_RATIO, False), (2.0 * CHORD_RATIO, True)):
        bad = np.vstack([pts[:11], pts[10:11] + ratio * h * radial, pts[11:]])
        if ok:
            SampledCurve(bad, closed=closed)
        else:
            with pytest.raises(DegenerateCurveError, match=r"too close for the spline: points\[10\] and points\[11\]"):
                SampledCurve(bad, closed=closed)
    # the closing chord of a closed curve is checked too
    with pytest.raises(DegenerateCurveError, match=r"points\[60\] and points\[0\]"):
        SampledCurve(np.vstack([pts, pts[:1] + 1e-5 * radial]))


def _stability_cases():
    """Point sets that are accepted: a circle with a near-duplicate closing point, the worst
    chord allowed (just above CHORD_RATIO, radial), an open spiral in 3-D, a torus loop."""
    circle = circle_points(100, 2.0)
    h = float(np.linalg.norm(circle[1] - circle[0]))
    worst = np.vstack([circle[:1], circle[:1] * (1.0 + 1.05 * CHORD_RATIO * h / 2.0), circle[1:]])
    u = np.linspace(0.0, 3.0, 80)
    spiral = np.stack([np.cos(2 * u) * (1 + u), np.sin(2 * u) * (1 + u), 0.5 * u], axis=-1)
    th = np.linspace(0.0, TWO_PI, 70, endpoint=False)
    loop = np.stack([6.0 + 1.2 * np.cos(th), 0.2 + 0.9 * np.sin(th)], axis=-1)
    return {
        "closing-duplicate": (np.vstack([circle, circle[:1] + [3.6e-10, 0.0]]), dict()),
        "worst-chord": (worst, dict()),
        "open-spiral-3d": (spiral, dict(closed=False)),
        "torus-loop": (loop, dict(periods=(TWO_PI, TWO_PI))),
    }


@pytest.mark.parametrize("name", list(_stability_cases()))
def test_points_perturbed_by_1e9_of_the_size_move_the_curve_by_at_most_1e6(name):
    points, kw = _stability_cases()[name]
    curve = SampledCurve(points, **kw)
    size = float(np.max(np.ptp(points, axis=0)))
    for seed in range(3):
        moved = SampledCurve(_perturbed(points, size, seed), **kw)
        assert _move(curve, moved) <= 1e-6 * size, (name, seed, _move(curve, moved) / size)


@pytest.mark.parametrize("closed", [True, False])
def test_from_waypoints_passes_through_waypoints(closed):
    w = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 3.0], [1.0, 4.0], [-1.0, 2.0]])
    c = SampledCurve.from_waypoints(w, closed=closed)
    assert c.closed is closed and c.is_static
    ring = np.vstack([w, w[:1]]) if closed else w
    chords = np.linalg.norm(np.diff(ring, axis=0), axis=-1)
    u = np.concatenate([[0.0], np.cumsum(chords)]) / chords.sum()
    if closed:
        u = u[:-1]
    # Interpolation condition at the knots: exact up to the round-off of the cubic's evaluation and
    # of the chord parameters (|r'| ~ total chord 14 times eps): 1e-13.
    np.testing.assert_allclose(c.evaluate(u), w, rtol=0, atol=1e-13)
    assert c.s_range == (0.0, 1.0)
    if not closed:
        np.testing.assert_allclose(c.evaluate([0.0, 1.0]), w[[0, -1]], rtol=0, atol=1e-13)  # as above


def test_open_sampled_curve_with_two_and_three_points_is_the_polyline_spline():
    two = SampledCurve([[0.0, 0.0], [2.0, 1.0]], closed=False)
    u = np.linspace(0.0, 1.0, 11)
    # Two points: the spline is the straight segment, linear in u.
    np.testing.assert_allclose(two.evaluate(u), u[:, None] * [2.0, 1.0], rtol=0, atol=1e-14)  # ulps of ~2
    three = SampledCurve([[0.0, 0.0], [1.0, 1.0], [2.0, 0.0]], closed=False)
    # Knots at chord parameters 0, 1/2, 1 (equal chords): interpolation, ulps of ~2.
    np.testing.assert_allclose(three.evaluate([0.0, 0.5, 1.0]), [[0, 0], [1, 1], [2, 0]], rtol=0, atol=1e-14)


def test_time_varying_sampled_curve_follows_its_points():
    """points(t) has 100 + int(t) points; the spline interpolates them at each t."""
    for t in [0.0, 2.5, 17.9]:
        pts = moving_circle_pts(t)
        u = np.arange(pts.shape[0]) / pts.shape[0]  # equal chords
        # Interpolation at the knots: round-off of coordinates up to ~20 and of u (|r'| ~ 12.6 eps).
        np.testing.assert_allclose(MOVING_SAMPLED.evaluate(u, t), pts, rtol=0, atol=1e-12)
        # Spline error bound 5/384 R (2 pi / m)^4 on a circle of radius 2 about (t, t/2).
        v = np.linspace(0, 1, 2001)
        rad = np.linalg.norm(MOVING_SAMPLED.evaluate(v, t) - [t, 0.5 * t], axis=-1)
        assert np.abs(rad - 2.0).max() <= 5 / 384 * 2.0 * (TWO_PI / pts.shape[0]) ** 4
    assert MOVING_SAMPLED.is_static is False
    assert MOVING_SAMPLED.has_time_parametrization is False
    with pytest.raises(ValueError, match="time_derivative"):
        MOVING_SAMPLED.time_derivative(0.5, 1.0)
    with pytest.raises(ValueError, match="points"):
        MOVING_SAMPLED.points  # noqa: B018


# --------------------------------------------------------------------------------------
# Bad input: each error names the argument
# --------------------------------------------------------------------------------------

def unit_circle(s, t):
    return np.stack([np.cos(s), np.sin(s)], -1)


PARAMETRIC_BAD = [
    # (kwargs, exception, match)
    (dict(r=lambda s, t: np.stack([s, s, s]), s_range=(0, 1), closed=False), CurveEvaluationError, r"^r must map"),
    (dict(r=lambda s, t: np.cos(s), s_range=(0, 1), closed=False), CurveEvaluationError, r"^r must map"),
    (dict(r=lambda s, t: np.cos(s)[:, None], s_range=(0, 1), closed=False), CurveEvaluationError, r"n >= 2"),
    (dict(r=lambda s, t: np.stack([s, np.sqrt(s - 0.5)], -1), s_range=(0, 1), closed=False),
     CurveEvaluationError, r"^r\(s, t\) returned a non-finite"),
    (dict(r=lambda s, t: np.stack([s, s / (t - 1.0)], -1), s_range=(0, 1), closed=False),
     CurveEvaluationError, r"^r\(s, t\) returned a non-finite"),
    (dict(r=lambda s, t: np.stack([s, s], -1)[: max(1, s.shape[0] - 1)], s_range=(0, 1), closed=False),
     CurveEvaluationError, r"^r must map"),
    (dict(r=lambda s, t: np.ones((s.shape[0], 2)), s_range=(0, 1), closed=False),
     DegenerateCurveError, r"^r describes"),
    (dict(r=lambda s, t: np.ones((s.shape[0], 3)), s_range=(0, 1), closed=True), DegenerateCurveError, r"^r describes"),
    (dict(r=lambda s, t: np.stack([s, s**2], -1), s_range=(0, 1), closed=True), DegenerateCurveError, r"closed=True"),
    (dict(r=unit_circle, s_range=(0.0, np.pi), closed=True), DegenerateCurveError, r"closed=True"),
    (dict(r=unit_circle, s_range=(1.0, 1.0)), ValueError, r"^s_range"),
    (dict(r=unit_circle, s_range=(2.0, 1.0)), ValueError, r"^s_range"),
    (dict(r=unit_circle, s_range=(0.0, np.nan)), ValueError, r"^s_range"),
    (dict(r=unit_circle, s_range=(0.0, np.inf)), ValueError, r"^s_range"),
    (dict(r=unit_circle, s_range=(0.0, 1.0, 2.0)), ValueError, r"^s_range"),
    (dict(r=unit_circle, samples=7), ValueError, r"^samples"),
    (dict(r=unit_circle, samples=0), ValueError, r"^samples"),
    (dict(r=unit_circle, samples=100.0), TypeError, r"^samples"),
    (dict(r=unit_circle, periods=(TWO_PI,)), ValueError, r"^periods"),
    (dict(r=unit_circle, periods=(TWO_PI, TWO_PI, TWO_PI)), ValueError, r"^periods"),
    (dict(r=unit_circle, periods=(TWO_PI, -1.0)), ValueError, r"^periods\[1\]"),
    (dict(r=unit_circle, periods=(0.0, None)), ValueError, r"^periods\[0\]"),
    (dict(r=unit_circle, periods=(np.nan, None)), ValueError, r"^periods\[0\]"),
    (dict(r=unit_circle, periods="2pi"), TypeError, r"^periods"),
    (dict(r=None), TypeError, r"^r must be callable"),
    (dict(r=3.0), TypeError, r"^r must be callable"),
    (dict(r=unit_circle, dr_ds=1.0), TypeError, r"^dr_ds must be callable"),
]


@pytest.mark.filterwarnings("ignore:invalid value:RuntimeWarning", "ignore:divide by zero:RuntimeWarning")
@pytest.mark.parametrize("kwargs, exc, match", PARAMETRIC_BAD)
def test_parametric_curve_bad_input(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        ParametricCurve(**kwargs)


def test_parametric_curve_bad_derivative_output():
    c = ParametricCurve(unit_circle, dr_ds=lambda s, t: np.zeros((s.shape[0], 3)))
    with pytest.raises(CurveEvaluationError, match=r"^dr_ds"):
        c.derivative([0.1, 0.2])
    c = ParametricCurve(unit_circle, dr_ds=lambda s, t: np.full((s.shape[0], 2), np.nan))
    with pytest.raises(CurveEvaluationError, match=r"^dr_ds"):
        c.derivative(0.3)
    c = ParametricCurve(lambda s, t: np.stack([np.cos(s) + t, np.sin(s)], -1), dr_dt=lambda s, t: np.ones(s.shape[0]))
    with pytest.raises(CurveEvaluationError, match=r"^dr_dt"):
        c.time_derivative(0.3, 1.0)


def test_curve_method_bad_s_and_t():
    c = ELLIPSE
    with pytest.raises(ValueError, match=r"^s must be finite"):
        c.evaluate([0.0, np.nan])
    with pytest.raises(ValueError, match=r"^s must be finite"):
        c.derivative(np.inf)
    with pytest.raises(TypeError, match=r"^s must be"):
        c.evaluate("0.5")
    for bad in (np.nan, np.inf, -np.inf):
        with pytest.raises(ValueError, match=r"^t must be finite"):
            c.evaluate(0.0, bad)
    with pytest.raises(ValueError, match=r"^t must be a scalar"):
        c.evaluate(0.0, np.array([0.0, 1.0]))
    with pytest.raises(TypeError, match=r"^t must be a real number"):
        c.evaluate(0.0, [0.0])
    with pytest.raises(TypeError, match=r"^t must be a real number"):
        c.evaluate(0.0, None)


def test_library_curves_bad_parameters():
    with pytest.raises(ValueError, match=r"^a must be > 0"):
        ellipse(-1.0, 1.0)
    with pytest.raises(ValueError, match=r"^b must be > 0"):
        ellipse(1.0, 0.0)
    with pytest.raises(ValueError, match=r"^radius must be > 0"):
        circle(0.0)
    with pytest.raises(ValueError, match=r"^center"):
        circle(1.0, (0.0,))
    with pytest.raises(ValueError, match=r"^center must be finite"):
        circle(1.0, (0.0, np.nan))
    with pytest.raises(ValueError, match=r"^end must differ"):
        segment([1.0, 1.0], [1.0, 1.0])
    with pytest.raises(ValueError, match=r"^end must have the shape"):
        segment([1.0, 1.0], [1.0, 1.0, 0.0])
    with pytest.raises(ValueError, match=r"^c1 must be > 0"):
        figure_eight(c1=0.0)
    with pytest.raises(ValueError, match=r"^h0 must be finite"):
        figure_eight(h0=np.inf)
    with pytest.raises(ValueError, match=r"^c3 must be > 0"):
        deforming_saddle(c3=-3.5)
    with pytest.raises(ValueError, match=r"^omega1 must be finite"):
        deforming_saddle(omega1=np.nan)
    with pytest.raises(ValueError):
        letter("Z")


CIRCLE_PTS = circle_points(40)

SAMPLED_BAD = [
    # (args, kwargs, exception, match)
    (([[0.0, 0.0]],), dict(closed=False), ValueError, r"^points must hold at least 2"),
    (([[0.0, 0.0], [1.0, 0.0]],), dict(closed=True), ValueError, r"^points must hold at least 3"),
    (([[0.0, 0.0], [1.0, 0.0], [0.0, 0.0]],), dict(closed=True), ValueError, r"^points must hold at least 3"),
    ((np.ones((10, 2)),), dict(closed=True), DegenerateCurveError, r"^points describe a curve of zero length"),
    ((np.ones((2, 3)),), dict(closed=False), DegenerateCurveError, r"^points describe a curve of zero length"),
    ((np.vstack([CIRCLE_PTS[:5], CIRCLE_PTS[4:]]),), dict(), DegenerateCurveError, r"^points has repeated consecutive"),
    ((np.vstack([CIRCLE_PTS[:1], CIRCLE_PTS]),), dict(closed=False), DegenerateCurveError, r"^points has repeated"),
    ((np.where(np.arange(40)[:, None] == 7, np.nan, CIRCLE_PTS),), dict(), ValueError, r"^points must be finite"),
    ((np.where(np.arange(40)[:, None] == 7, np.inf, CIRCLE_PTS),), dict(), ValueError, r"^points must be finite"),
    ((CIRCLE_PTS[:, :1],), dict(), ValueError, r"^points must have shape \(m, n\)"),
    ((CIRCLE_PTS.ravel(),), dict(), ValueError, r"^points must have shape \(m, n\)"),
    ((CIRCLE_PTS,), dict(samples=7), ValueError, r"^samples"),
    ((CIRCLE_PTS,), dict(periods=(TWO_PI,)), ValueError, r"^periods"),
    ((CIRCLE_PTS,), dict(periods=(TWO_PI, -2.0)), ValueError, r"^periods\[1\]"),
    ((lambda t: np.ones((5, 2)),), dict(), DegenerateCurveError, r"^points\(t\) describe"),
    ((lambda t: [[0.0, 0.0]],), dict(closed=False), ValueError, r"^points\(t\) must hold"),
]


@pytest.mark.parametrize("args, kwargs, exc, match", SAMPLED_BAD)
def test_sampled_curve_bad_input(args, kwargs, exc, match):
    with pytest.raises(exc, match=match):
        SampledCurve(*args, **kwargs)


def test_from_waypoints_bad_input():
    with pytest.raises(ValueError, match=r"^points must hold at least 3"):
        SampledCurve.from_waypoints([[0, 0], [1, 1]], closed=True)
    with pytest.raises(DegenerateCurveError, match=r"^points has repeated consecutive"):
        SampledCurve.from_waypoints([[0, 0], [1, 1], [1, 1], [2, 0]], closed=False)


def test_time_varying_sampled_curve_bad_output_at_later_times():
    """The function of t is checked at every t it is called with."""
    def pts(t):
        if t >= 3.0:
            return np.ones((10, 3))  # changes dimension
        if t >= 2.0:
            return np.where(np.arange(40)[:, None] == 3, np.nan, CIRCLE_PTS)
        if t >= 1.0:
            return CIRCLE_PTS[:2]  # too few for a closed curve
        return CIRCLE_PTS

    c = SampledCurve(pts)
    c.evaluate(0.5, 0.0)
    with pytest.raises(CurveEvaluationError, match=r"points\(t\) must hold at least 3"):
        c.evaluate(0.5, 1.0)
    with pytest.raises(CurveEvaluationError, match=r"points\(t\) must be finite"):
        c.evaluate(0.5, 2.0)
    with pytest.raises(CurveEvaluationError, match=r"points\(t\) must keep dimension 2"):
        c.evaluate(0.5, 3.0)


def test_closed_torus_curve_accepts_a_last_point_repeating_the_first_modulo_a_period():
    """Appendix: on a torus, p_last = p_0 + k T closes the curve like p_last = p_0 does."""
    th = np.linspace(0.0, TWO_PI, 50, endpoint=False)
    q = np.stack([np.cos(th), th], axis=1)
    repeated = SampledCurve(np.vstack([q, q[:1] + [0.0, TWO_PI]]), closed=True, periods=(None, TWO_PI))
    plain = SampledCurve(q, closed=True, periods=(None, TWO_PI))
    assert repeated.points.shape == (50, 2)
    s = np.linspace(0.0, 1.0, 33)
    # Same points, same spline: bit-identical evaluation.
    np.testing.assert_array_equal(repeated.evaluate(s), plain.evaluate(s))
