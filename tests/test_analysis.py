"""Tests of ``curvefield.analysis`` against the theory of the paper.

Paper: Rezende, Goncalves, Pimenta, "Constructive Time-Varying Vector Fields for Robot
Navigation" (IEEE T-RO 2022). Sections used: III-A (Assumption 3, eq. 8), IV
(Assumption 5, Prop. 3, eqs. 32-38), V (Def. 9-10, Lemmas 10-11, Prop. 4, eqs. 40-52)
and VI-C (eqs. 53-55 and the printed numbers of the two flights).

Every expected value below is a closed form derived in a comment, a number printed in
the paper, or an independent brute-force / re-implementation written in this file
(own central differences, own RK4, own medial-axis search). No expected value is copied
from the library's output.
"""

from __future__ import annotations

import numpy as np
import pytest

from curvefield import (
    ArctanGain,
    AssumptionError,
    CustomGain,
    ParametricCurve,
    RationalGain,
    SampledCurve,
    VectorField,
)
from curvefield.analysis import (
    approachability,
    entry_time,
    local_speed,
    singular_constant,
    singular_points,
    ultimate_bound,
    unapproachability_threshold,
)
from curvefield.curves import circle, deforming_saddle, ellipse, figure_eight, letter, segment
from curvefield.curves.letters import letter_outline

TWO_PI = 2.0 * np.pi
# Coarse samples of a ParametricCurve (its documented default), used to bound the
# error of a max over s taken on those samples.
PARAMETRIC_SAMPLES = 1024


# ======================================================================================
# Independent helpers
# ======================================================================================

def _stack(*cols):
    return np.stack(np.broadcast_arrays(*cols), axis=-1)


def translating_circle(w, radius=3.0, centre=None, analytic=True):
    """``r(s, t) = c + w t + R [cos s, sin s, 0...]`` (rigid translation at velocity w)."""
    w = np.asarray(w, dtype=float)
    n = w.shape[0]
    c = np.zeros(n) if centre is None else np.asarray(centre, dtype=float)
    pad = n - 2

    def r(s, t):
        ring = _stack(radius * np.cos(s), radius * np.sin(s), *[0.0 * s] * pad)
        return c + w * t + ring

    kw = {}
    if analytic:
        kw["dr_ds"] = lambda s, t: _stack(-radius * np.sin(s), radius * np.cos(s), *[0.0 * s] * pad)
        kw["dr_dt"] = lambda s, t: np.broadcast_to(w, (s.shape[0], n)).copy()
    return ParametricCurve(r, (0.0, TWO_PI), closed=True, static=False, **kw)


def fast_circle(radius=3.0, samples=128):
    """A static circle with exact derivatives and a small coarse grid (fast to project).

    The closest point is refined to 1e-12 on the circle itself, so fewer coarse samples
    change only the cost, not the field; the simulations below need ~5000 evaluations.
    (d2r/ds2 is left to the library's differences: it only steers the refinement, whose
    root g(s) = 0 uses the exact dr/ds, and this is measured to be faster.)
    """
    return ParametricCurve(
        lambda s, t: _stack(radius * np.cos(s), radius * np.sin(s)),
        (0.0, TWO_PI),
        closed=True,
        dr_ds=lambda s, t: _stack(-radius * np.sin(s), radius * np.cos(s)),
        samples=samples,
        static=True,
    )


def rk4(f, x0, dt, steps, t0=0.0):
    """Classical RK4 for ``x' = f(x, t, k)`` (k: step index, for piecewise-constant inputs)."""
    x = np.array(x0, dtype=float)
    out = np.empty((steps + 1,) + x.shape)
    out[0] = x
    t = t0
    for k in range(steps):
        k1 = f(x, t, k)
        k2 = f(x + 0.5 * dt * k1, t + 0.5 * dt, k)
        k3 = f(x + 0.5 * dt * k2, t + 0.5 * dt, k)
        k4 = f(x + dt * k3, t + dt, k)
        x = x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        t += dt
        out[k + 1] = x
    return out


def arctan_G(kf, D):
    return (2.0 / np.pi) * np.arctan(kf * np.asarray(D, dtype=float))


def arctan_Ginv(kf, y):
    return np.tan(0.5 * np.pi * np.asarray(y, dtype=float)) / kf


def grid(xs, ys):
    return np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1)


# --- the ellipse x = a cos s, y = b sin s and its singular segment ----------------------
#
# Closest points of x_P = (p, 0): the optimality condition (eq. 12)
#   (x_P - r(s)) . r'(s) = -a p sin s + (a^2 - b^2) sin s cos s = 0
# has, besides sin s = 0 (the vertices, local maxima here), the pair s = +-arccos(c) with
#   c = cos s = a p / (a^2 - b^2),            valid while |p| < (a^2 - b^2) / a,
# so the singular set is the segment |x| <= (a^2 - b^2)/a, y = 0 (centres of curvature of
# the vertices at its ends).
#
# K(x_P) of eqs. (42), (49): the two closest points are y = (a c, b sg), z = (a c, -b sg)
# with sg = sin s > 0. Then z - y = (0, -2 b sg), |z - y|^2 = 4 b^2 sg^2, the unit tangent
# T(y) = (-a sg, b c) / |r'| with |r'| = sqrt(a^2 sg^2 + b^2 c^2), and
#   (z - y) . T(y) = -2 b^2 sg c / |r'|,
#   Gamma(x_P; y) = 2 D |(z - y) . T(y)| / |z - y|^2 = D |c| / (|r'| sg),
# the same for y and z by symmetry, so K = Gamma (eq. 49), with D = |x_P - y|.

A_ELL, B_ELL = 3.0, 1.5
SEG_HALF = (A_ELL**2 - B_ELL**2) / A_ELL  # 2.25


def ellipse_singular_data(p, a=A_ELL, b=B_ELL):
    """(D, K, y) at x_P = (p, 0) from the closed forms above."""
    c = a * p / (a * a - b * b)
    sg = np.sqrt(1.0 - c * c)
    speed = np.sqrt(a * a * sg * sg + b * b * c * c)
    D = np.hypot(p - a * c, b * sg)
    K = D * abs(c) / (speed * sg)
    return D, K, np.array([a * c, b * sg])


def critical_kf(p):
    """kf with G(D(x_P)) = K/sqrt(K^2+1) for the arctan gain: tan(pi thr / 2) / D."""
    D, K, _ = ellipse_singular_data(p)
    thr = K / np.sqrt(K * K + 1.0)
    return np.tan(0.5 * np.pi * thr) / D


# ======================================================================================
# local_speed: v_m of Assumption 3, eq. (8)
# ======================================================================================

@pytest.mark.parametrize("analytic", [True, False])
@pytest.mark.parametrize("w", [(0.3, 0.4), (-1.2, 0.5), (0.0, 0.7)])
def test_local_speed_translating_circle_is_speed(w, analytic):
    # Psi_T = (I - T T^T) w; its norm |w| |sin(angle(T, w))| reaches |w| where T is
    # orthogonal to w, so v_m = |w| for every t.
    curve = translating_circle(w, radius=3.0, centre=(1.0, -2.0), analytic=analytic)
    vm = local_speed(curve, [0.0, 1.5, 7.0])
    speed = float(np.linalg.norm(w))
    # The max over the 1024 samples of s is refined at the vertex of the parabola through
    # the largest samples (the sampled max alone would be low by |w| (1 - cos(pi/1024)),
    # 5e-6 relative); 1e-9 covers central differences in t (~1e-10 relative).
    assert speed - 1e-9 <= vm <= speed + 1e-9


def test_local_speed_translating_circle_3d():
    # A circle in the plane z = 0 translating with w = (0.3, 0, 0.4): the z part is always
    # normal; the x part is normal where T = (0, +-1, 0) (s = 0 is a sample): v_m = |w|.
    curve = translating_circle((0.3, 0.0, 0.4), radius=2.0)
    # s = 0 is one of the samples, where (I - T T^T) w = w exactly: only rounding remains.
    assert local_speed(curve, [0.0, 2.0]) == pytest.approx(0.5, abs=1e-12)


@pytest.mark.parametrize("analytic", [True, False])
def test_local_speed_rotating_circle_is_zero(analytic):
    # r(s, t) = R [cos(s + w t), sin(s + w t)]: dr/dt = R w T, purely tangential, so
    # Pi_T dr/dt = 0 and v_m = 0 (the rotation is an "internal movement", Sec. II).
    R, om = 3.0, 0.7
    kw = {}
    if analytic:
        kw["dr_dt"] = lambda s, t: _stack(-R * om * np.sin(s + om * t), R * om * np.cos(s + om * t))
    curve = ParametricCurve(lambda s, t: _stack(R * np.cos(s + om * t), R * np.sin(s + om * t)),
                            (0.0, TWO_PI), static=False, **kw)
    # The tangential speed is R w = 2.1; central differences in t are accurate to ~1e-10
    # relative, so the leftover normal part is far below 1e-8.
    assert local_speed(curve, [0.0, 1.0, 4.0]) == pytest.approx(0.0, abs=1e-8)


@pytest.mark.parametrize("a_rate", [0.2, -0.35])
def test_local_speed_growing_circle(a_rate):
    # r(s, t) = (R0 + a t)[cos s, sin s]: dr/dt = a [cos s, sin s] is normal everywhere,
    # so |Pi_T dr/dt| = |a| at every s: v_m = |a| (no sampling loss).
    R0 = 3.0
    curve = ParametricCurve(lambda s, t: (R0 + a_rate * t) * _stack(np.cos(s), np.sin(s)),
                            (0.0, TWO_PI), static=False)
    # Only the central difference in t (relative accuracy ~1e-10) separates it from |a|.
    assert local_speed(curve, [0.0, 2.0, 5.0]) == pytest.approx(abs(a_rate), abs=1e-8)


@pytest.mark.parametrize("curve", [
    circle(2.0), ellipse(3.0, 1.0), figure_eight(), segment([0.0, 0.0], [1.0, 2.0]), letter("U"),
], ids=["circle", "ellipse", "eight", "segment", "letter"])
def test_local_speed_static_curves_are_zero(curve):
    # Static curves: dD/dt = 0 (Sec. III-B: "for static curves it vanishes").
    assert local_speed(curve, [0.0, 3.0]) == 0.0


def test_local_speed_static_parametric_detected_without_flag():
    # A formula that ignores t: detected as static, v_m = 0.
    curve = ParametricCurve(lambda s, t: _stack(np.cos(s), 2.0 * np.sin(s)), (0.0, TWO_PI))
    assert local_speed(curve, [0.0, 10.0]) == 0.0


# --- the deforming saddle of eq. (55), by brute force -----------------------------------

def saddle_r(s, t, c1=5.0, c2=5.0, c3=3.5, w1=0.05, w2=0.025, h0=7.0):
    """Eq. (55): R_z(w1 t) [c1 cos s, c2 sin s, h0 + c3 cos(w2 t) cos(s)^2]."""
    s, t = np.broadcast_arrays(np.asarray(s, float), np.asarray(t, float))
    x, y = c1 * np.cos(s), c2 * np.sin(s)
    z = h0 + c3 * np.cos(w2 * t) * np.cos(s) ** 2
    C, S = np.cos(w1 * t), np.sin(w1 * t)
    return np.stack([C * x - S * y, S * x + C * y, z], axis=-1)


def saddle_normal_speed(s, t, ks=1e-5, kt=1e-4):
    """|(I - T T^T) dr/dt| with dr/dt and T from our own central differences."""
    v = (saddle_r(s, t + kt) - saddle_r(s, t - kt)) / (2.0 * kt)
    T = (saddle_r(s + ks, t) - saddle_r(s - ks, t)) / (2.0 * ks)
    T = T / np.linalg.norm(T, axis=-1, keepdims=True)
    nv = v - np.sum(v * T, axis=-1, keepdims=True) * T
    return np.linalg.norm(nv, axis=-1)


def test_local_speed_deforming_saddle_matches_a_fine_brute_force():
    # The normal speed (the test's own differences) on 2^18 samples of s at the same times: its max
    # is within max|f''| ds^2 / 8 ~ 1e-10 f of the true max. The library samples 1024
    # points and refines each local max at its parabola's vertex (error ~ds^4).
    s = TWO_PI * np.arange(2**18) / 2**18
    times = np.linspace(0.0, 192.0, 13)
    brute = max(float(np.max(saddle_normal_speed(s, t))) for t in times)
    # Central differences with steps 1e-5 (s) and 2^-17 s (t): ~1e-10 relative.
    assert local_speed(deforming_saddle(), times) == pytest.approx(brute, rel=1e-8)


def test_local_speed_deforming_saddle_dense_brute_force():
    # Dense brute force over s (4096 samples) and t in [0, 192] s (step 0.5 s, the flight
    # of Fig. 7). The paper reports v_m = 0.265 m/s, the max of |Psi_T| *measured* in
    # flight (Sec. VI-C2); the stated constants of eq. (55) give a smaller value, about
    # 0.151 m/s (the max of this brute force, reached near t = 142 s).
    s = TWO_PI * np.arange(4096) / 4096
    times = np.linspace(0.0, 192.0, 385)
    V = saddle_normal_speed(s[None, :], times[:, None])
    i = np.unravel_index(np.argmax(V), V.shape)[0]
    brute = float(V.max())
    assert 0.14 < brute < 0.265  # well below the paper's measured 0.265 m/s
    vm = local_speed(deforming_saddle(), times[max(i - 1, 0): i + 2])
    # Both take the max at the same times; the 4096-grid's max misses the true max by at
    # most max|f''| ds^2 / 8 (|f''| a few times f: ~1e-6 f), the library's refined max by
    # far less, and never exceeds it.
    assert brute - 1e-9 <= vm <= brute * (1.0 + 1e-5)


def test_local_speed_time_varying_sampled_curve():
    # A moving point sequence: 200 points of a circle translating at w. Its spline moves
    # rigidly with the points, so v_m = |w| (as for the parametric translating circle);
    # the field takes the motion from re-solved closest points (Sec. VI-A).
    w = np.array([0.3, -0.4])
    u = TWO_PI * np.arange(200) / 200

    def pts(t):
        return np.stack([3.0 * np.cos(u), 3.0 * np.sin(u)], axis=-1) + w * t

    vm = local_speed(SampledCurve(pts, closed=True), [0.0, 1.0, 2.5])
    speed = float(np.linalg.norm(w))
    # Coarse stage: 1000 samples of a near-circle, the nearest within ~pi/1000 of the
    # maximizing angle -> loss <= |w| (1 - cos(pi/1000)) = 2.5e-6; the velocity is a
    # central difference of closest points refined to 1e-12 in s with step 1e-4 s, whose
    # error is mostly tangential (removed by Pi_T); 1e-6 bounds the rest.
    sampling = speed * (1.0 - np.cos(np.pi / 1000))
    assert speed - sampling - 1e-6 <= vm <= speed + 1e-6


def test_local_speed_is_max_over_given_times():
    # r = R [cos s, sin s] + sin(t) w: dr/dt = cos(t) w, so the local speed at time t is
    # |cos t| |w| and v_m over the given times is max |cos t| |w|.
    w = np.array([0.0, 0.6])
    R = 2.0
    curve = ParametricCurve(lambda s, t: _stack(R * np.cos(s), R * np.sin(s)) + np.sin(t) * w,
                            (0.0, TWO_PI), static=False,
                            dr_dt=lambda s, t: np.broadcast_to(np.cos(t) * w, (s.shape[0], 2)).copy())
    # At t = pi/2 only cos(pi/2) ~ 6e-17 is left: rounding.
    assert local_speed(curve, [np.pi / 2]) == pytest.approx(0.0, abs=1e-15)
    # s = 0 is a sample with T = (0, 1) parallel to w, s = pi/2 one with T orthogonal:
    # the max over the samples is attained exactly (rounding only).
    assert local_speed(curve, [np.pi / 2, 1.0]) == pytest.approx(np.cos(1.0) * 0.6, rel=1e-12)
    assert local_speed(curve, np.array([[1.0, np.pi / 2], [2.5, 3.0]])) == pytest.approx(
        abs(np.cos(3.0)) * 0.6, rel=1e-12)


def test_local_speed_samples_argument():
    # An explicit s grid: 4 samples of the translating circle at s = 0, pi/2, pi, 3pi/2.
    # With w = (0, 0.7), T at s = 0 is (0, 1) parallel to w (normal part 0) and at s = pi/2
    # it is (-1, 0) orthogonal to w: the max over these samples is exactly |w|.
    curve = translating_circle((0.0, 0.7))
    # Exact arithmetic except for cos(pi/2) ~ 6e-17 in the tangent: rounding only.
    assert local_speed(curve, 0.0, samples=4) == pytest.approx(0.7, abs=1e-12)


# ======================================================================================
# ultimate_bound: eq. (32), eq. (53) for the arctan gain
# ======================================================================================

@pytest.mark.parametrize("kf, v_r, v_m, du", [
    (1.0, 1.0, 0.0, 0.5), (2.0, 1.2, 0.0, 0.81), (1.8, 2.1, 0.265, 1.1), (0.3, 5.0, 2.0, 0.01),
])
def test_ultimate_bound_arctan_closed_form(kf, v_r, v_m, du):
    # Eq. (53): G^-1(y) = tan(pi y / 2)/kf with y = Delta_u / (v_r - v_m).
    expected = np.tan(0.5 * np.pi * du / (v_r - v_m)) / kf
    # Same formula evaluated in a different order: a few ulps.
    assert ultimate_bound(ArctanGain(kf), v_r, v_m, du) == pytest.approx(expected, rel=1e-12)


def test_ultimate_bound_figure_eight_paper_number():
    # Sec. VI-C1: kf = 2 m^-1, v_r = 1.2 m/s, v_m = 0 (static curve), Delta_u = 0.81 m/s
    # give I = {D <= 0.89 m} (printed to 2 decimals).
    assert round(ultimate_bound(ArctanGain(2.0), 1.2, 0.0, 0.81), 2) == 0.89


def test_ultimate_bound_figure_eight_with_measured_vm():
    # The figure-eight is static: local_speed gives exactly 0, the v_m used in Sec. VI-C1.
    vm = local_speed(figure_eight(), [0.0])
    assert vm == 0.0
    assert round(ultimate_bound(ArctanGain(2.0), 1.2, vm, 0.81), 2) == 0.89


@pytest.mark.parametrize("kf", [0.5, 1.0, 3.0])
@pytest.mark.parametrize("y", [0.0, 0.1, 0.5, 0.9, 0.999])
def test_ultimate_bound_rational_closed_form(kf, y):
    # G = D / sqrt(D^2 + kf^2)  =>  G^-1(y) = kf y / sqrt(1 - y^2).
    v_r, v_m = 2.0, 0.4
    du = y * (v_r - v_m)
    expected = kf * y / np.sqrt(1.0 - y * y)
    # du/(v_r - v_m) recovers y to 1 ulp; near y = 1 the factor 1/sqrt(1 - y^2) amplifies
    # it by 1/(1 - y) = 1e3 at most: rel 1e-10 is ample.
    assert ultimate_bound(RationalGain(kf), v_r, v_m, du) == pytest.approx(expected, rel=1e-10, abs=0)


@pytest.mark.parametrize("make_gain, inverse", [
    (lambda: CustomGain(lambda D: 1.0 - np.exp(-D)), lambda y: -np.log1p(-y)),
    (lambda: CustomGain(lambda D: np.tanh(2.0 * D)), lambda y: np.arctanh(y) / 2.0),
    (lambda: (lambda D: np.tanh(2.0 * D)), lambda y: np.arctanh(y) / 2.0),  # plain callable
], ids=["1-exp", "tanh", "callable"])
@pytest.mark.parametrize("du", [0.05, 0.4, 0.7])
def test_ultimate_bound_custom_gain_numeric_inverse(make_gain, inverse, du):
    # The CustomGain inverse is a bisection to float resolution; the closed forms are
    # exact. v_r - v_m = 0.8.
    expected = inverse(du / 0.8)
    # Bisection to the last bit of D, plus the conditioning 1/(D G'(D)) of the inverse
    # (at most ~10 here) times the ulp of G: 1e-12 relative.
    assert ultimate_bound(make_gain(), 1.0, 0.2, du) == pytest.approx(expected, rel=1e-12)


def test_ultimate_bound_zero_disturbance_is_zero():
    # Delta_u = 0: the tube collapses to the curve (Sec. IV), G^-1(0) = 0.
    for gain in (ArctanGain(1.0), RationalGain(2.0), CustomGain(lambda D: 1.0 - np.exp(-D))):
        assert ultimate_bound(gain, 1.0, 0.3, 0.0) == 0.0


def test_ultimate_bound_monotone():
    # Sec. IV: the tube grows with Delta_u and with the curve's speed v_m.
    g = ArctanGain(1.5)
    du = np.linspace(0.0, 0.69, 40)
    b_du = [ultimate_bound(g, 1.0, 0.3, d) for d in du]
    assert np.all(np.diff(b_du) > 0.0)
    vm = np.linspace(0.0, 0.79, 40)
    b_vm = [ultimate_bound(g, 1.0, v, 0.2) for v in vm]
    assert np.all(np.diff(b_vm) > 0.0)
    # And it is unbounded as Delta_u -> v_r - v_m (G^-1(y) -> inf as y -> 1).
    assert ultimate_bound(g, 1.0, 0.3, 0.7 * (1 - 1e-9)) > 1e8


def test_ultimate_bound_assumption_5():
    # Assumption 5: Delta_u < v_r - v_m, otherwise no tube.
    g = ArctanGain(1.0)
    with pytest.raises(AssumptionError, match="Assumption 5"):
        ultimate_bound(g, 1.0, 0.4, 0.6)  # equality
    with pytest.raises(AssumptionError, match="delta_u"):
        ultimate_bound(g, 1.0, 0.4, 0.9)
    with pytest.raises(AssumptionError):
        ultimate_bound(g, 1.0, 0.0, 1.0)


def test_ultimate_bound_assumption_3():
    # Assumption 3: v_m < v_r.
    g = ArctanGain(1.0)
    with pytest.raises(AssumptionError, match="Assumption 3"):
        ultimate_bound(g, 1.0, 1.0, 0.0)
    with pytest.raises(AssumptionError, match="v_m"):
        ultimate_bound(g, 1.0, 1.5, 0.1)
    assert issubclass(AssumptionError, ValueError)


@pytest.mark.parametrize("args, name", [
    ((1.0, 0.0, -0.1), "delta_u"), ((1.0, 0.0, np.nan), "delta_u"), ((1.0, 0.0, np.inf), "delta_u"),
    ((1.0, -0.1, 0.1), "v_m"), ((1.0, np.nan, 0.1), "v_m"), ((1.0, np.inf, 0.1), "v_m"),
    ((-1.0, 0.0, 0.1), "v_r"), ((0.0, 0.0, 0.1), "v_r"), ((np.nan, 0.0, 0.1), "v_r"),
])
def test_ultimate_bound_bad_values(args, name):
    with pytest.raises(ValueError, match=name):
        ultimate_bound(ArctanGain(1.0), *args)


def test_ultimate_bound_bad_types():
    with pytest.raises(TypeError, match="gain"):
        ultimate_bound(3.0, 1.0, 0.0, 0.1)
    with pytest.raises(TypeError, match="v_r"):
        ultimate_bound(ArctanGain(1.0), "1", 0.0, 0.1)
    with pytest.raises(TypeError, match="delta_u"):
        ultimate_bound(ArctanGain(1.0), 1.0, 0.0, [0.1, 0.2])
    with pytest.raises(TypeError, match="v_m"):
        ultimate_bound(ArctanGain(1.0), 1.0, None, 0.1)


# ======================================================================================
# Prop. 3 in simulation: the invariant tube of eq. (32)
# ======================================================================================
#
# For the static circle of radius R, Psi_T = 0 and eta = v_r (eq. 24), so with
# x' = Psi + delta:  D' = grad D . x' = -v_r G(D) + (D/|D|) . delta   (eq. 34 with equality
# when delta is along D/|D|). The adversarial disturbance delta = c D/|D| gives the scalar
# ODE D' = c - v_r G(D), whose equilibrium D* = G^-1(c / v_r) is stable.

R_SIM, VR_SIM, KF_SIM, DU_SIM = 3.0, 1.0, 1.0, 0.5
DT, STEPS = 0.01, 1200


def _unit_away_from_circle(x):
    """(x - x*)/|x - x*| for the circle |x| = R_SIM, from its geometry."""
    r = np.linalg.norm(x, axis=-1, keepdims=True)
    return np.sign(r - R_SIM) * x / r


@pytest.fixture(scope="module")
def prop3_runs():
    """One batch RK4 run: adversarial trajectories, then random-disturbance ones."""
    field = VectorField(fast_circle(R_SIM), VR_SIM, ArctanGain(KF_SIM))
    factors = np.array([0.5, 0.9, 0.99, 0.9])
    D0_adv = np.array([0.01, 0.01, 0.01, 1.5])  # the last one starts outside the tube
    th_adv = np.array([0.3, 1.9, 4.0, 5.5])
    x_adv = (R_SIM + D0_adv)[:, None] * np.stack([np.cos(th_adv), np.sin(th_adv)], -1)
    c_adv = factors * DU_SIM

    M = 0.25  # max |delta| of the random disturbance, < Delta_u
    D0_rnd = np.array([2.0, 1.0, 0.4, 2.0, 1.0, 0.4])
    side = np.array([1, 1, 1, -1, -1, -1])  # outside / inside the circle
    th_rnd = np.array([0.0, 1.0, 2.0, 3.0, 4.0, 5.0])
    x_rnd = (R_SIM + side * D0_rnd)[:, None] * np.stack([np.cos(th_rnd), np.sin(th_rnd)], -1)
    rng = np.random.default_rng(12345)
    ang = rng.uniform(0.0, TWO_PI, (STEPS, x_rnd.shape[0]))
    mag = M * np.sqrt(rng.uniform(0.0, 1.0, (STEPS, x_rnd.shape[0])))
    delta_rnd = mag[..., None] * np.stack([np.cos(ang), np.sin(ang)], -1)  # |delta| <= M

    na = x_adv.shape[0]
    X0 = np.concatenate([x_adv, x_rnd])

    def rhs(x, t, k):
        d = np.empty_like(x)
        d[:na] = c_adv[:, None] * _unit_away_from_circle(x[:na])
        d[na:] = delta_rnd[k]  # piecewise constant on each step
        return field(x, t) + d

    traj = rk4(rhs, X0, DT, STEPS)
    D = np.abs(np.linalg.norm(traj, axis=-1) - R_SIM)  # distance to the circle, by geometry
    return dict(D_adv=D[:, :na], c=c_adv, factors=factors, D0_adv=D0_adv,
                D_rnd=D[:, na:], D0_rnd=D0_rnd, M=M, t=DT * np.arange(STEPS + 1))


def _scalar_reference(D0, c, T, dt=1e-3):
    """D' = c - v_r G(D) by RK4 with a ten times smaller step (the theory's radial ODE)."""
    def f(D):
        return c - VR_SIM * arctan_G(KF_SIM, D)
    D = np.array(D0, dtype=float)
    out = [D.copy()]
    n = int(round(T / dt))
    for k in range(n):
        k1 = f(D)
        k2 = f(D + 0.5 * dt * k1)
        k3 = f(D + 0.5 * dt * k2)
        k4 = f(D + dt * k3)
        D = D + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        if (k + 1) % 10 == 0:
            out.append(D.copy())
    return np.array(out)


def test_prop3_adversarial_distance_follows_radial_ode(prop3_runs):
    r = prop3_runs
    ref = _scalar_reference(r["D0_adv"], r["c"], STEPS * DT)
    # RK4 at dt = 0.01 on a smooth system (unit speed, curvature 1/3, Lipschitz <= 1) over
    # 12 s: global error O(dt^4) ~ 1e-8 at worst (measured ~1e-11); the reference has a
    # 10x smaller step. So 1e-8 is a safe bound.
    np.testing.assert_allclose(r["D_adv"], ref, rtol=0, atol=1e-8)


def _equilibrium_envelope(D0, D_star, T):
    """Bound on |D(T) - D*| for D' = c - v_r G(D): for D between D* and D0 the secant
    slope (G(D) - G(D*))/(D - D*) is at least G'(max(D0, D*)) (G concave), so
    |D(T) - D*| <= |D0 - D*| exp(-v_r G'_min T)."""
    Dmax = np.maximum(D0, D_star)
    rate = VR_SIM * (2.0 / np.pi) * KF_SIM / (1.0 + (KF_SIM * Dmax) ** 2)
    return np.abs(D0 - D_star) * np.exp(-rate * T)


def test_prop3_adversarial_converges_to_equilibrium_below_bound(prop3_runs):
    r = prop3_runs
    bound = ultimate_bound(ArctanGain(KF_SIM), VR_SIM, 0.0, DU_SIM)
    assert bound == pytest.approx(np.tan(np.pi / 4) / KF_SIM, rel=1e-12)  # eq. (53): 1.0
    D_star = arctan_Ginv(KF_SIM, r["c"] / VR_SIM)  # where eta G = |delta|
    assert np.all(D_star < bound)
    # Envelope of the radial ODE, plus 1e-8 for the integration error (previous test).
    envelope = _equilibrium_envelope(r["D0_adv"], D_star, STEPS * DT) + 1e-8
    assert np.all(np.abs(r["D_adv"][-1] - D_star) <= envelope)
    # Trajectories started inside the tube never leave it (positive invariance of I);
    # the one started outside enters it.
    inside = r["D0_adv"] < bound
    assert np.all(r["D_adv"][:, inside] < bound)
    assert r["D_adv"][-1, ~inside] < bound


def test_prop3_bound_is_tight(prop3_runs):
    # As |delta| -> Delta_u the equilibrium G^-1(|delta|/v_r) -> G^-1(Delta_u/v_r): the
    # bound of eq. (32) cannot be improved for this disturbance.
    r = prop3_runs
    bound = ultimate_bound(ArctanGain(KF_SIM), VR_SIM, 0.0, DU_SIM)
    order = np.argsort(r["factors"][:3])
    finals = r["D_adv"][-1, :3][order]
    assert np.all(np.diff(finals) > 0.0)
    # Factor 0.99: D* = tan(0.99 pi/4) = 0.98441, 0.0156 below the bound; the simulated
    # distance is below D* by at most the envelope (+1e-8 integration error).
    f = r["factors"][:3][order][-1]
    D_star = arctan_Ginv(KF_SIM, f * DU_SIM / VR_SIM)
    lag = _equilibrium_envelope(r["D0_adv"][:3][order][-1], D_star, STEPS * DT) + 1e-8
    assert bound - D_star < 0.016
    assert bound - finals[-1] <= (bound - D_star) + lag
    assert lag < 0.03  # the simulation is long enough for the comparison to mean something
    # And the gap closes as the factor -> 1: G^-1 has slope <= (pi/2)(1 + kf^2 bound^2)/kf
    # below the bound, so bound - D*(f) <= (pi/2)(1 + 1) (1 - f) Delta_u/v_r.
    for f in (0.999, 0.99999):
        gap = bound - arctan_Ginv(KF_SIM, f * DU_SIM / VR_SIM)
        assert 0.0 < gap <= np.pi * (1.0 - f) * DU_SIM / VR_SIM


def test_prop3_random_disturbance_stays_in_tube_after_entry_time(prop3_runs):
    r = prop3_runs
    bound = ultimate_bound(ArctanGain(KF_SIM), VR_SIM, 0.0, DU_SIM)
    t = r["t"]
    for j, D0 in enumerate(r["D0_rnd"]):
        T_in = entry_time(D0, 0.0, DU_SIM, r["M"])
        assert T_in == pytest.approx(D0 / (DU_SIM - r["M"]), rel=1e-15)  # eq. (37)
        assert T_in < t[-1] - 2.0  # the horizon covers the entry time with margin
        Dj = r["D_rnd"][:, j]
        # Eq. (38): t > T => x in I (strict; 1e-9 covers the RK4 error, ~1e-11 measured).
        assert np.all(Dj[t > T_in] < bound + 1e-9)
        # Eq. (36): outside I, D' <= -(Delta_u - M): D(t) <= max(D0 - (Delta_u - M) t, bound).
        assert np.all(Dj <= np.maximum(D0 - (DU_SIM - r["M"]) * t, bound) + 1e-9)


# ======================================================================================
# entry_time: eq. (37)
# ======================================================================================

@pytest.mark.parametrize("D0, t0, du, m", [
    (10.0, 0.0, 0.8, 0.3), (0.0, 5.0, 1.0, 0.0), (3.5, -2.0, 0.5, 0.49), (1.0, 100.0, 2.0, 1.0),
])
def test_entry_time_formula(D0, t0, du, m):
    # T(D0, t0) = t0 + D0 / (Delta_u - max|delta_u|).
    assert entry_time(D0, t0, du, m) == pytest.approx(t0 + D0 / (du - m), rel=1e-15, abs=1e-15)


def test_entry_time_monotone():
    # Farther start or smaller margin: later entry.
    assert entry_time(2.0, 0.0, 1.0, 0.5) > entry_time(1.0, 0.0, 1.0, 0.5)
    assert entry_time(1.0, 0.0, 1.0, 0.9) > entry_time(1.0, 0.0, 1.0, 0.5)


@pytest.mark.parametrize("m", [0.5, 0.6, 5.0])
def test_entry_time_needs_a_margin(m):
    # max|delta_u| >= Delta_u: eq. (37) has no finite value.
    with pytest.raises(ValueError, match="max_disturbance"):
        entry_time(1.0, 0.0, 0.5, m)


@pytest.mark.parametrize("args, name", [
    ((-1.0, 0.0, 1.0, 0.5), "D0"), ((np.nan, 0.0, 1.0, 0.5), "D0"), ((np.inf, 0.0, 1.0, 0.5), "D0"),
    ((1.0, np.nan, 1.0, 0.5), "t0"), ((1.0, np.inf, 1.0, 0.5), "t0"),
    ((1.0, 0.0, 0.0, 0.0), "delta_u"), ((1.0, 0.0, -1.0, 0.0), "delta_u"), ((1.0, 0.0, np.nan, 0.0), "delta_u"),
    ((1.0, 0.0, 1.0, -0.1), "max_disturbance"), ((1.0, 0.0, 1.0, np.nan), "max_disturbance"),
])
def test_entry_time_bad_values(args, name):
    with pytest.raises(ValueError, match=name):
        entry_time(*args)


@pytest.mark.parametrize("args, name", [
    (("1", 0.0, 1.0, 0.5), "D0"), ((1.0, None, 1.0, 0.5), "t0"),
    ((1.0, 0.0, [1.0], 0.5), "delta_u"), ((1.0, 0.0, 1.0, "x"), "max_disturbance"),
])
def test_entry_time_bad_types(args, name):
    with pytest.raises(TypeError, match=name):
        entry_time(*args)


# ======================================================================================
# singular_points: Def. 2, the green sets of Fig. 4
# ======================================================================================

H_GRID = 0.1


@pytest.mark.parametrize("axis", [
    np.linspace(-3.0, 3.0, 61),                   # the centre is a grid point
    np.linspace(-2.95, 2.95, 60),                 # the centre is the middle of a cell
    -2.95 + H_GRID * np.arange(60),               # same, built another way (other rounding)
], ids=["centre-on-grid", "centre-in-cell", "centre-in-cell-arange"])
def test_singular_points_circle_centre(axis):
    g = grid(axis, axis)
    mask = singular_points(circle(2.0), g)
    assert mask.shape == g.shape[:-1]
    e = np.linalg.norm(g, axis=-1)
    # The only singular point is the centre. At offset e from it the distances to the
    # circle span [2 - e, 2 + e]: the whole curve is within tol of the distance iff
    # 2 e <= tol = sqrt(2) h (the default), i.e. e <= sqrt(2) h / 2. A grid cell's
    # nearest corner is within sqrt(2) h / 2, so at least one point is flagged.
    assert mask.any()
    assert np.all(e[mask] <= np.sqrt(2.0) * H_GRID)
    # Exactly the points within about sqrt(2) h / 2: the sampled max distance is below
    # the true one by at most 2 (1 - cos(pi/1024)) < 1e-5, and the grid's spacing is h to
    # a few ulps: a 1e-4 relative band around the boundary is left undecided.
    half = np.sqrt(2.0) * H_GRID / 2.0
    assert np.all(mask[e < half * (1 - 1e-4)])
    assert not np.any(mask[e > half * (1 + 1e-4)])


@pytest.mark.parametrize("centre", [(0.03, 0.04), (-0.05, 0.05), (0.05, 0.0), (0.049, 0.049)])
def test_singular_points_circle_offset_centre(centre):
    # Same characterization for a circle whose centre is anywhere in a cell.
    g = grid(np.linspace(-3.0, 3.0, 61), np.linspace(-3.0, 3.0, 61))
    mask = singular_points(circle(2.0, center=centre), g)
    e = np.linalg.norm(g - np.asarray(centre), axis=-1)
    half = np.sqrt(2.0) * H_GRID / 2.0
    assert mask.any()
    # Boundary band 1e-4 relative: sampled max and grid spacing, as above.
    assert np.all(mask[e < half * (1 - 1e-4)])
    assert not np.any(mask[e > half * (1 + 1e-4)])


def _segment_distance(P):
    """Distance to the singular segment |x| <= SEG_HALF, y = 0 of the ellipse."""
    return np.hypot(np.maximum(np.abs(P[..., 0]) - SEG_HALF, 0.0), P[..., 1])


@pytest.mark.parametrize("y_shift", [0.0, H_GRID / 2], ids=["axis-on-grid", "axis-between-rows"])
def test_singular_points_ellipse_segment(y_shift):
    xs = np.round(np.arange(-40, 41) * H_GRID, 12)
    ys = np.arange(-25, 26) * H_GRID + y_shift
    g = grid(xs, ys)
    mask = singular_points(ellipse(A_ELL, B_ELL), g)
    P = g[mask]
    assert P.shape[0] > 0
    # Flagged points lie within h of the segment (h: grid step; the band |D1 - D2| <= tol
    # around the segment is |y| <~ tol / (2 sin psi) with psi the angle of the normals).
    assert np.all(_segment_distance(P) <= H_GRID + 1e-12)
    # Far points are never flagged (the first check, restated for points beyond 2h).
    far = _segment_distance(g) > 2 * H_GRID
    assert not np.any(mask[far])
    # The segment is covered: every column with |x| < SEG_HALF - 2h has a flagged point
    # within h of (x, 0) (near the ends the two closest points merge, so we stop 2h early).
    for x in xs[np.abs(xs) < SEG_HALF - 2 * H_GRID]:
        near = np.hypot(P[:, 0] - x, P[:, 1]) <= H_GRID + 1e-12
        assert near.any(), f"no flagged point near ({x}, 0)"


def test_singular_points_ellipse_exact_points_and_tolerance():
    # Points exactly on the segment are flagged for any tolerance (exact ties); points
    # just off it are flagged only when the tolerance exceeds the distance gap.
    E = ellipse(A_ELL, B_ELL)
    on = np.array([[p, 0.0] for p in (-2.0, -1.0, 0.0, 0.7, 1.9)])
    assert singular_points(E, on, tolerance=1e-9).all()
    # At (0, e): distances to (0, b) and (0, -b) are b - e and b + e: gap 2 e.
    off = np.array([[0.0, 0.01]])
    assert not singular_points(E, off, tolerance=0.019).any()
    assert singular_points(E, off, tolerance=0.021).all()
    # Outside the ellipse and beyond the segment's ends: one closest point.
    assert not singular_points(E, [[2.6, 0.0], [4.0, 0.0], [0.0, 2.0], [0.0, -3.0]], tolerance=1e-6).any()


def _point_in_polygon(P, V):
    """Even-odd rule against the polygon vertices V (k, 2), vectorized over P (..., 2)."""
    x, y = P[..., 0][..., None], P[..., 1][..., None]
    x0, y0 = V[:, 0], V[:, 1]
    x1, y1 = np.roll(V[:, 0], -1), np.roll(V[:, 1], -1)
    crosses = (y0 > y) != (y1 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xc = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
    return np.sum(crosses & (x < xc), axis=-1) % 2 == 1


def _local_minimum_pairs(d, arc_step, thr, sep):
    """Pairs of discrete local minima of the cyclic d, both within thr of min(d), more
    than sep apart along the curve (arc length = index distance * arc_step)."""
    n = d.shape[0]
    dmin = d.min()
    loc = np.flatnonzero((d <= np.roll(d, 1)) & (d <= np.roll(d, -1)) & (d <= dmin + thr))
    if loc.size < 2:
        return False
    k = np.abs(loc[:, None] - loc[None, :])
    arc = np.minimum(k, n - k) * arc_step
    return bool(np.any(arc > sep))


def _continuum(d, arc_step, sep, atol=1e-9):
    """An arc longer than sep of samples all at the minimum distance (a centre of
    curvature of a circular arc: a continuum of closest points, like a circle's centre)."""
    at_min = d <= d.min() + atol
    if at_min.all():
        return True
    # Longest cyclic run of True.
    run = best = 0
    for v in np.concatenate([at_min, at_min]):
        run = run + 1 if v else 0
        best = max(best, run)
    return min(best, d.shape[0]) * arc_step > sep


def test_singular_points_letter_matches_brute_force_medial_axis():
    curve = letter("U")
    P = curve.points  # the 1000 points of Fig. 4
    steps = np.linalg.norm(np.roll(P, -1, axis=0) - P, axis=1)
    arc_step = steps.mean()  # letter_points are equally spaced in arc length
    h = 0.125
    ax = h * np.arange(-52, 53)  # [-6.5, 6.5], contains the points used below
    g = grid(ax, ax)
    mask = singular_points(curve, g)
    tol = np.sqrt(2.0) * h  # the documented default for a grid of step h
    sep = 3 * h  # < 0.47, the quarter-arc of the letter's 0.3 fillets

    flagged = g[mask]
    assert flagged.shape[0] > 0
    # The medial axis runs inside the strokes and outside, in the U's gap.
    inside = _point_in_polygon(flagged, letter_outline("U"))
    assert inside.any() and (~inside).any()
    # Points singular by symmetry of the outline are flagged: centre lines of the legs
    # and of the bottom bar (distance 1 to both sides), the centre of the gap (three
    # sides at distance 3), above the gap (equidistant from the two leg tops).
    for q in ([-4.0, 0.0], [4.0, 2.0], [0.0, -4.0], [0.0, 0.0], [0.0, 6.0]):
        i, j = np.argmin(np.abs(ax - q[0])), np.argmin(np.abs(ax - q[1]))
        assert np.allclose(g[i, j], q) and mask[i, j], q

    # Every flagged point has two separate near-closest points. A tie of the library
    # (|D1 - D2| <= tol between refined minima) shows at the samples as two discrete
    # local minima within tol + 1.1 * spacing of the sampled minimum: each refined
    # minimum is within one sample spacing (arc ~ chord, <1% longer on 0.3 fillets) of
    # its sample and D is 1-Lipschitz along the curve. Or it is a fillet's centre, whose
    # closest points form a 90 degree arc (a continuum, like the centre of a circle).
    margin = 1.1 * steps.max()
    for x in flagged:
        d = np.linalg.norm(P - x, axis=1)
        assert _local_minimum_pairs(d, arc_step, tol + margin, sep) or _continuum(d, arc_step, sep), x

    # Conversely, random unflagged points have no separate pair within tol/4: such a pair
    # would give refined distances within tol/4 + spacing (0.10) < tol (0.177) of each
    # other, which the library must report.
    rng = np.random.default_rng(7)
    unflagged = g[~mask]
    for x in unflagged[rng.choice(unflagged.shape[0], 200, replace=False)]:
        d = np.linalg.norm(P - x, axis=1)
        assert not _local_minimum_pairs(d, arc_step, tol / 4, sep), x


def _u_fillet_centres(radius=0.3):
    """Centres of the 0.3 fillets of the U's outline: at each (right-angle) corner v with
    unit edge directions d_in, d_out, the arc is tangent to both edges 0.3 from v, so its
    centre is v + 0.3 (d_out - d_in) (on the side the outline turns to)."""
    V = letter_outline("U")
    d_in = V - np.roll(V, 1, axis=0)
    d_out = np.roll(V, -1, axis=0) - V
    d_in /= np.linalg.norm(d_in, axis=1, keepdims=True)
    d_out /= np.linalg.norm(d_out, axis=1, keepdims=True)
    assert np.allclose(np.sum(d_in * d_out, axis=1), 0.0)  # all corners are right angles
    return V + radius * (d_out - d_in)


def test_singular_points_letter_fillet_centres():
    # The centre of a circular fillet is at the same distance from every point of the
    # arc: a continuum of closest points (like the centre of a circle), not in U.
    curve = letter("U")
    P = curve.points
    arc_step = np.linalg.norm(np.roll(P, -1, axis=0) - P, axis=1).mean()
    C = _u_fillet_centres()
    for x in C:
        d = np.linalg.norm(P - x, axis=1)
        assert d.min() == pytest.approx(0.3, abs=1e-12)  # samples lie on the arcs: rounding
        # The quarter arc (0.47 long) holds >= 8 samples at that distance, spanning more
        # than 0.3 (0.47 minus two sample spacings); 1e-12: rounding of exact arc points.
        assert _continuum(d, arc_step, 0.3, atol=1e-12)
    # The spline through the samples departs from the arcs by about spacing^2 * curvature
    # / 8 = 0.055^2 * 3.3 / 8 ~ 1.3e-3 < 1e-2: with tolerance 1e-2 the whole fillet (two
    # separate parts 0.47 apart) is within tolerance of the distance.
    tol = 1e-2
    batch = singular_points(curve, C, tolerance=tol)
    single = np.array([bool(singular_points(curve, x, tolerance=tol)) for x in C])
    assert np.array_equal(batch, single)  # batch == loop
    assert batch.all()


def test_singular_points_shapes():
    E = ellipse(A_ELL, B_ELL)
    pts = np.zeros((3, 4, 5, 2))
    pts[..., 0] = np.linspace(-1.0, 1.0, 5)
    pts[1, 2, :, 1] = 0.5
    mask = singular_points(E, pts, tolerance=1e-6)
    assert mask.shape == (3, 4, 5) and mask.dtype == bool
    # Batch == loop (and the y = 0 points are on the singular segment).
    for idx in np.ndindex(3, 4):
        assert np.array_equal(mask[idx], singular_points(E, pts[idx], tolerance=1e-6))
    assert mask[0, 0].all() and not mask[1, 2].any()
    single = singular_points(E, [0.0, 0.0], tolerance=1e-6)
    assert single.shape == () and bool(single)


def test_singular_points_bad_inputs():
    E = ellipse(A_ELL, B_ELL)
    g = grid(np.linspace(-1, 1, 5), np.linspace(-1, 1, 5))
    with pytest.raises(TypeError, match="curve"):
        singular_points("ellipse", g)
    with pytest.raises(ValueError, match="points"):
        singular_points(E, np.zeros((4, 3)))
    with pytest.raises(ValueError, match="points"):
        singular_points(E, [[0.0, np.nan], [1.0, 0.0]])
    with pytest.raises(ValueError, match="points"):
        singular_points(E, [[0.0, np.inf], [1.0, 0.0]])
    with pytest.raises(TypeError, match="points"):
        singular_points(E, "grid")
    with pytest.raises(ValueError, match="points"):
        singular_points(E, 1.0)
    for tol in (-0.1, 0.0, np.nan):
        with pytest.raises(ValueError, match="tolerance"):
            singular_points(E, g, tolerance=tol)
    with pytest.raises(TypeError, match="tolerance"):
        singular_points(E, g, tolerance="0.1")
    with pytest.raises(ValueError, match="^t must"):
        singular_points(E, g, t=np.nan)
    with pytest.raises(TypeError, match="^t must"):
        singular_points(E, g, t="0")
    # One point cannot define a grid resolution: the default tolerance needs two.
    with pytest.raises(ValueError, match="tolerance"):
        singular_points(E, [[0.0, 0.0]])


# ======================================================================================
# singular_constant K(x_P): eqs. (42), (49); threshold eq. (52)
# ======================================================================================

@pytest.mark.parametrize("p", [0.5, 1.0, 1.5, -1.5, 2.0, -2.2])
def test_singular_constant_ellipse_closed_form(p):
    # K = D |cos s| / (|r'| sin s) with cos s = a p / (a^2 - b^2) (derived at the top).
    D, K, _ = ellipse_singular_data(p)
    # Closest points refined to 1e-12 in s; K is smooth in s: 1e-8 relative.
    assert singular_constant(ellipse(A_ELL, B_ELL), [p, 0.0]) == pytest.approx(K, rel=1e-8)


def test_singular_constant_ellipse_centre_is_zero():
    # p = 0: closest points (0, +-b), z - y vertical, T(y) horizontal: (z-y).T = 0, K = 0.
    D, K, _ = ellipse_singular_data(0.0)
    assert K == 0.0 and D == B_ELL
    # The closest points are refined to |ds| <= 1e-12 * 2 pi, so cos s ~ 6e-12 and
    # K ~ D |cos s| / (|r'| sin s) ~ 1.5 * 6e-12 / 3 = 3e-12: bound 1e-10.
    assert singular_constant(ellipse(A_ELL, B_ELL), [0.0, 0.0]) == pytest.approx(0.0, abs=1e-10)


def test_singular_constant_ellipse_value_p15():
    # p = 1.5: c = 2/3, sin s = sqrt(5)/3, |r'| = sqrt(6), D = sqrt(3/2): K = 1/sqrt(5).
    D, K, _ = ellipse_singular_data(1.5)
    assert D == pytest.approx(np.sqrt(1.5), rel=1e-15) and K == pytest.approx(1 / np.sqrt(5), rel=1e-15)


def test_singular_constant_circle_centre_is_zero():
    # Centre of a circle: every point is closest; z antipodal to y gives (z - y) . T(y) = 0,
    # so Gamma(y) = 0 for every y and K = 0 (eq. 42). 1024 samples (even) hold each
    # sample's antipode: rounding only.
    assert singular_constant(circle(2.0), [0.0, 0.0]) == pytest.approx(0.0, abs=1e-12)
    assert singular_constant(circle(1.5, center=(1.0, -2.0)), [1.0, -2.0]) == pytest.approx(0.0, abs=1e-12)


def test_singular_constant_circle_centre_odd_samples():
    # With an odd number m of samples the continuum lacks exact antipodes: for z at
    # angle phi from y, Gamma = |sin phi| / (1 - cos phi) = cot(|phi|/2), smallest for
    # the sample nearest the antipode, phi = pi - pi/m: Gamma = tan(pi/(2m)). So
    # 0 <= K <= tan(pi/(2m)) (K = 0 in the continuum).
    m = 1023
    c = ParametricCurve(lambda s, t: _stack(2 * np.cos(s), 2 * np.sin(s)), (0.0, TWO_PI),
                        samples=m, static=True)
    # 1e-12: rounding on top of the sampling bound.
    assert 0.0 <= singular_constant(c, [0.0, 0.0]) <= np.tan(np.pi / (2 * m)) + 1e-12


@pytest.mark.parametrize("x", [[0.0, 0.5], [0.0, 1e-4], [2.5, 0.0], [5.0, 0.0], [0.0, -3.0]])
def test_singular_constant_rejects_regular_points(x):
    # These points have a single closest point (off the segment, beyond its ends, outside).
    with pytest.raises(ValueError, match="x_P"):
        singular_constant(ellipse(A_ELL, B_ELL), x)


def test_singular_constant_bad_inputs():
    E = ellipse(A_ELL, B_ELL)
    with pytest.raises(TypeError, match="curve"):
        singular_constant("E", [0.0, 0.0])
    with pytest.raises(ValueError, match="x_P"):
        singular_constant(E, [[0.0, 0.0], [1.0, 0.0]])
    with pytest.raises(ValueError, match="x_P"):
        singular_constant(E, [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="x_P"):
        singular_constant(E, [0.0, np.nan])
    with pytest.raises(TypeError, match="x_P"):
        singular_constant(E, "origin")
    with pytest.raises(ValueError, match="tolerance"):
        singular_constant(E, [0.0, 0.0], tolerance=-1.0)
    with pytest.raises(ValueError, match="^t must"):
        singular_constant(E, [0.0, 0.0], t=np.inf)


@pytest.mark.parametrize("K", [0.0, 0.1, 1.0, 0.447, 7.5, 1e6])
def test_unapproachability_threshold_formula(K):
    # Eq. (52): G > K / sqrt(K^2 + 1), from G/H > K and G^2 + H^2 = 1.
    thr = unapproachability_threshold(K)
    # Same expression, rounding only.
    assert thr == pytest.approx(K / np.sqrt(K * K + 1.0), rel=1e-15, abs=0)
    assert 0.0 <= thr < 1.0
    # Equivalent form: thr / sqrt(1 - thr^2) = K (G/H = K on the threshold); the
    # conditioning near thr -> 1 costs up to K^2 ulps.
    if K > 0:
        assert thr / np.sqrt(1.0 - thr * thr) == pytest.approx(K, rel=1e-15 * max(1.0, K * K) * 10)


def test_unapproachability_threshold_large_K():
    # K/sqrt(K^2+1) increases to 1: for huge finite K it is 1 to double precision.
    Ks = np.array([1.0, 1e10, 1e100, 1e160, 1e300])
    thr = np.array([unapproachability_threshold(k) for k in Ks])
    assert np.all(np.diff(thr) >= 0.0)
    # 1 - thr ~ 1/(2K^2): 1 to double precision from K = 1e10 on.
    assert np.all(thr[1:] == pytest.approx(1.0, abs=1e-15))


def test_unapproachability_threshold_bad_inputs():
    for K in (-1.0, np.nan, np.inf):
        with pytest.raises(ValueError, match="K"):
            unapproachability_threshold(K)
    with pytest.raises(TypeError, match="K"):
        unapproachability_threshold("1")


# ======================================================================================
# approachability: Prop. 4
# ======================================================================================

P_APPROACH = [1.0, 1.5, -2.0]


@pytest.mark.parametrize("p", P_APPROACH)
def test_approachability_distance_and_gain(p):
    # D(x_P) and G(D(x_P)) of the Approachability record, against the closed forms.
    D, _, _ = ellipse_singular_data(p)
    kf = 1.3
    a = approachability(VectorField(ellipse(A_ELL, B_ELL), 1.0, ArctanGain(kf)), [p, 0.0])
    # Closest-point refinement to 1e-12 in s; D is stationary in s there: 1e-12 relative.
    assert a.distance == pytest.approx(D, rel=1e-12)
    assert a.G == pytest.approx(arctan_G(kf, D), rel=1e-12)


@pytest.mark.parametrize("p", P_APPROACH)
@pytest.mark.parametrize("factor", [1.0001, 1.5, 10.0])
def test_approachability_above_critical_kf(p, factor):
    # G(D) > K/sqrt(K^2+1) <=> kf > tan(pi thr / 2)/D: unapproachable (Prop. 4).
    kf = factor * critical_kf(p)
    D, K, _ = ellipse_singular_data(p)
    assert arctan_G(kf, D) > K / np.sqrt(K * K + 1.0)
    a = approachability(VectorField(ellipse(A_ELL, B_ELL), 1.0, ArctanGain(kf)), [p, 0.0])
    assert a.unapproachable


@pytest.mark.parametrize("p", P_APPROACH)
@pytest.mark.parametrize("factor", [0.9999, 0.5, 0.1])
def test_approachability_below_critical_kf(p, factor):
    # Below the critical gain the sufficient condition (50) fails: not certified.
    kf = factor * critical_kf(p)
    D, K, _ = ellipse_singular_data(p)
    thr = K / np.sqrt(K * K + 1.0)
    assert arctan_G(kf, D) < thr
    a = approachability(VectorField(ellipse(A_ELL, B_ELL), 1.0, ArctanGain(kf)), [p, 0.0])
    # K relative accuracy ~1e-8 (closest points to 1e-12): far inside the 1e-4 margin.
    assert a.K == pytest.approx(K, rel=1e-8)
    assert a.threshold == pytest.approx(thr, rel=1e-8)
    assert not a.unapproachable


def test_approachability_critical_kf_closed_form_p15():
    # p = 1.5: K = 1/sqrt(5), thr = 1/sqrt(6), D = sqrt(3/2):
    # kf_c = tan(pi / (2 sqrt 6)) / sqrt(3/2), about 0.6095 m^-1 (checks our helpers).
    assert critical_kf(1.5) == pytest.approx(np.tan(np.pi / (2 * np.sqrt(6.0))) / np.sqrt(1.5), rel=1e-14)


def test_approachability_threshold_p15():
    a = approachability(VectorField(ellipse(A_ELL, B_ELL), 1.0, ArctanGain(1.0)), [1.5, 0.0])
    # Closed form 1/sqrt(6); K from closest points refined to 1e-12: 1e-8 relative.
    assert a.threshold == pytest.approx(1.0 / np.sqrt(6.0), rel=1e-8)


def test_approachability_circle_centre():
    # K = 0 at the centre of a circle: any G > 0 makes it unapproachable (Prop. 4).
    a = approachability(VectorField(circle(2.0), 1.0, ArctanGain(0.01)), [0.0, 0.0])
    assert a.K == pytest.approx(0.0, abs=1e-12)  # rounding only (see above)
    assert a.distance == pytest.approx(2.0, rel=1e-12)  # all points at distance R
    assert a.unapproachable


def test_approachability_bad_inputs():
    field = VectorField(ellipse(A_ELL, B_ELL), 1.0, ArctanGain(1.0))
    with pytest.raises(TypeError, match="field"):
        approachability(ellipse(A_ELL, B_ELL), [0.0, 0.0])
    with pytest.raises(ValueError, match="x_P"):
        approachability(field, [0.0, np.nan])
    with pytest.raises(ValueError, match="x_P"):
        approachability(field, [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="x_P"):
        approachability(field, [0.0, 0.5])  # a regular point: Sec. V does not apply


def test_prop4_simulation_trajectories_leave_singular_segment():
    # Prop. 4 in simulation: with kf above the critical gain of every start point, a
    # trajectory started next to the singular segment, x0 = (p, +-1e-3), moves away from
    # it (|y| grows) and never crosses y = 0 where Prop. 4 certifies the segment.
    ps = np.array([-2.0, -1.0, 0.0, 1.0, 1.5, 2.0])
    kf = 2.0 * max(critical_kf(p) for p in ps)
    # kf_c(q) grows from 0 at q = 0 to infinity at the ends (K -> inf as sin s -> 0): the
    # certified part of the segment is |q| < q_c with kf_c(q_c) = kf (bisection).
    lo, hi = 2.0, SEG_HALF * (1 - 1e-12)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if critical_kf(mid) < kf else (lo, mid)
    q_c = lo
    assert 2.0 < q_c < SEG_HALF
    field = VectorField(ellipse(A_ELL, B_ELL), 1.0, ArctanGain(kf))
    y0 = 1e-3
    X0 = np.concatenate([np.stack([ps, np.full_like(ps, y0)], -1),
                         np.stack([ps, np.full_like(ps, -y0)], -1)])
    traj = rk4(lambda x, t, k: field(x, t), X0, DT, 150)  # 1.5 s at v_r = 1
    x, y = traj[..., 0], traj[..., 1]
    # Wherever y changes sign between two steps, the crossing (linear interpolation of the
    # step) is outside the certified segment. (The runs from p = +-2 slide outwards and
    # cross just beyond the segment's end, near the uncertified tip; others go round a
    # vertex on the ellipse.)
    k, j = np.nonzero(np.sign(y[1:]) != np.sign(y[:-1]))
    lam = y[k, j] / (y[k, j] - y[k + 1, j])
    x_cross = x[k, j] + lam * (x[k + 1, j] - x[k, j])
    assert np.all(np.abs(x_cross) > q_c)
    # The runs started away from the ends never cross at all in these 1.5 s.
    middle = np.abs(X0[:, 0]) <= 1.0
    assert np.all(y[:, middle] * np.sign(X0[middle, 1]) > 0.0)
    # They move away: for |p| <= 1.5, |y| increases for the first 0.5 s (the field points
    # mostly at the closest point, off the axis) and ends over 100 times larger.
    ay = np.abs(y[:, np.abs(X0[:, 0]) <= 1.5])
    assert np.all(np.diff(ay[:51], axis=0) > 0.0)
    assert np.all(ay[50] > 100 * y0)


# ======================================================================================
# Bad inputs of local_speed
# ======================================================================================

def test_local_speed_bad_inputs():
    moving = translating_circle((0.3, 0.4))
    with pytest.raises(TypeError, match="curve"):
        local_speed("circle", 0.0)
    with pytest.raises(TypeError, match="times"):
        local_speed(moving, "0")
    with pytest.raises(ValueError, match="times"):
        local_speed(moving, [])
    with pytest.raises(ValueError, match="times"):
        local_speed(moving, [0.0, np.nan])
    with pytest.raises(ValueError, match="times"):
        local_speed(moving, [0.0, np.inf])
    with pytest.raises(ValueError, match="samples"):
        local_speed(moving, 0.0, samples=1)
    with pytest.raises(TypeError, match="samples"):
        local_speed(moving, 0.0, samples=2.5)
    with pytest.raises(TypeError, match="samples"):
        local_speed(moving, 0.0, samples=True)


def test_local_speed_static_curve_validates_samples():
    with pytest.raises(ValueError, match="samples"):
        local_speed(circle(1.0), 0.0, samples=1)
    with pytest.raises(TypeError, match="samples"):
        local_speed(circle(1.0), 0.0, samples=2.5)
