"""The vector field of eqs. (19)-(25) against the theory of Sec. II-IV and VI-A.

Every expected value is computed independently of the library: closed forms (circle,
segment, moving circles), the paper's identities (Lemmas 2, 5, 6; eq. 23/24; Prop. 2's
dP/dt = -eta G D), finite differences of the field, and the invariances of Sec. II
(parametrization, direction of travel).

Accuracy budget used by the tolerances: the closest point is refined to
|delta s| <= 1e-12 (s1 - s0) (projection.REFINE_TOL), so geometric quantities (D, T*,
x*) carry errors ~1e-11 in the curve's length units for these O(1)-10 m curves.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from curvefield import (
    ArctanGain,
    AssumptionError,
    FieldSample,
    ParametricCurve,
    RationalGain,
    SampledCurve,
    VectorField,
    closest_point,
)
from curvefield.analysis import local_speed
from curvefield.curves import circle, deforming_saddle, ellipse, figure_eight, segment, trefoil

TWO_PI = 2.0 * np.pi

# ----------------------------------------------------------------------------------------
# Module-level curves (built once) and helpers
# ----------------------------------------------------------------------------------------

R0, C0 = 2.0, np.array([0.5, -1.0])
CIRCLE = circle(R0, C0)
SEGMENT = segment((0.0, 0.0), (10.0, 0.0))
EIGHT = figure_eight()
SADDLE = deforming_saddle()
TREFOIL = trefoil()
EA, EB, EC = 3.0, 1.5, np.array([0.4, -0.2])
ELLIPSE = ellipse(EA, EB, EC)

# A circle translating with constant velocity W (Psi(x, t) = F(x - c(t))).
W = np.array([0.3, -0.2])


def _translating_r(s, t):
    return C0 + W * t + R0 * np.stack([np.cos(s), np.sin(s)], axis=-1)


def _translating_dr_ds(s, t):
    return R0 * np.stack([-np.sin(s), np.cos(s)], axis=-1)


def _translating_dr_dt(s, t):
    return np.broadcast_to(W, (s.shape[0], 2)).copy()


MOVING = ParametricCurve(_translating_r, dr_ds=_translating_dr_ds, dr_dt=_translating_dr_dt)
MOVING_FD = ParametricCurve(_translating_r)  # no derivatives: central differences in s and t
_U400 = np.linspace(0.0, TWO_PI, 400, endpoint=False)
MOVING_SAMPLED = SampledCurve(lambda t: C0 + W * t + R0 * np.stack([np.cos(_U400), np.sin(_U400)], axis=-1))

# A circle whose radius grows, R(t) = GROW_R0 + GROW_A t, and one rotating about its centre,
# each without derivatives (central differences), with analytic dr/dt, and as moving points.
GROW_R0, GROW_A, SPIN, SPIN_R = 1.0, 0.4, 0.7, 1.5


def _growing_r(s, t):
    return (GROW_R0 + GROW_A * t) * np.stack([np.cos(s), np.sin(s)], axis=-1)


def _rotating_r(s, t):
    return SPIN_R * np.stack([np.cos(s + SPIN * t), np.sin(s + SPIN * t)], axis=-1)


GROWING = ParametricCurve(_growing_r)
ROTATING = ParametricCurve(_rotating_r)
GROWING_VARIANTS = [
    ("fd", GROWING),
    ("analytic", ParametricCurve(_growing_r, dr_dt=lambda s, t: GROW_A * np.stack([np.cos(s), np.sin(s)], axis=-1))),
    ("sampled", SampledCurve(lambda t: _growing_r(_U400, t))),
]
ROTATING_VARIANTS = [
    ("fd", ROTATING),
    ("analytic", ParametricCurve(_rotating_r, dr_dt=lambda s, t: SPIN * SPIN_R * np.stack(
        [-np.sin(s + SPIN * t), np.cos(s + SPIN * t)], axis=-1))),
    # The points move along the circle: the sequence re-made at each t is the same circle.
    ("sampled", SampledCurve(lambda t: _rotating_r(_U400, t))),
]

RNG_SEED = 20220101


def rng(k=0):
    return np.random.default_rng(RNG_SEED + k)


def unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def norm(v):
    return np.linalg.norm(v, axis=-1)


def arctan_G(D, kf):
    return (2.0 / np.pi) * np.arctan(kf * D)


def arctan_H(D, kf):
    return np.sqrt(1.0 - arctan_G(D, kf) ** 2)


def circle_parts(x, c, R, kf, clockwise=False):
    """Closed form of Psi_G and Psi_H for the circle ``c + R [cos s, sin s]`` (eqs. 19-20).

    D = |x - c| - R (signed), the closest point is on the ray from c through x, the
    distance vector is ``D radial``, so Psi_G = -G(|D|) sign(D) radial; the unit tangent
    of the counter-clockwise parametrization is radial rotated by +90 degrees.
    """
    d = x - c
    rad = unit(d)
    Dsig = norm(d) - R
    tang = np.stack([-rad[..., 1], rad[..., 0]], axis=-1)
    if clockwise:
        tang = -tang
    psi_G = -(arctan_G(np.abs(Dsig), kf) * np.sign(Dsig))[..., None] * rad
    psi_H = arctan_H(np.abs(Dsig), kf)[..., None] * tang
    return psi_G, psi_H, rad, tang, Dsig


def points_around(c, R, k, count, rmin=0.2, rmax=3.0):
    """Random points at radii in [rmin R, rmax R] about c (away from its centre, the one
    point where the closest point of a circle is not unique)."""
    g = rng(k)
    ang = g.uniform(0, TWO_PI, count)
    rad = R * g.uniform(rmin, rmax, count)
    return c + rad[:, None] * np.stack([np.cos(ang), np.sin(ang)], axis=-1)


def box_points(curve, t, k, count, spread=1.5):
    """Random points in a box about the curve (spread x its extent)."""
    pts = curve.evaluate(np.linspace(*curve.s_range, 200), t)
    lo, hi = pts.min(0), pts.max(0)
    mid, half = (lo + hi) / 2, np.maximum((hi - lo) / 2, 1.0) * spread
    return mid + rng(k).uniform(-1, 1, (count, curve.dim)) * half


def well_inside_U(field, X, t, margin):
    """Mask of points whose second-best local candidate is at least ``margin`` farther.

    Finite differences and comparisons between fields need a unique closest point in a
    neighbourhood (x in U, Def. 2), not merely at x.
    """
    p = closest_point(field.curve, X, t)
    d = p.candidates_distance
    other = np.abs(p.candidates_s - p.s[..., None]) > 1e-6
    gap = np.where(other, d - d[..., :1], np.inf).min(axis=-1)
    return (gap > margin) & ~p.ambiguous


STATIC_CASES = [
    ("circle", CIRCLE, 0.0),
    ("ellipse", ELLIPSE, 0.0),
    ("figure_eight", EIGHT, 0.0),
    ("trefoil", TREFOIL, 0.0),
]
MOVING_CASES = [
    ("saddle-t0", SADDLE, 0.0),
    ("saddle-t37", SADDLE, 37.25),
    ("translating", MOVING, 1.7),
    ("translating-fd", MOVING_FD, 1.7),
    ("growing", GROWING, 0.5),
    ("rotating", ROTATING, 2.0),
    ("sampled-moving", MOVING_SAMPLED, 1.7),
]
ALL_CASES = STATIC_CASES + MOVING_CASES


def field_for(curve, gain=None, v_r=2.1, **kw):
    return VectorField(curve, v_r=v_r, gain=gain or ArctanGain(1.8), **kw)


# ----------------------------------------------------------------------------------------
# |Psi| = v_r (Problem 1, Lemma 6) and the structure of eq. (22)
# ----------------------------------------------------------------------------------------

@pytest.mark.parametrize("name, curve, t", ALL_CASES, ids=[c[0] for c in ALL_CASES])
def test_norm_is_v_r_everywhere(name, curve, t):
    f = field_for(curve)
    near = curve.evaluate(rng(1).uniform(*curve.s_range, 20), t) + rng(2).normal(size=(20, curve.dim)) * 1e-6
    on = curve.evaluate(rng(3).uniform(*curve.s_range, 10), t)
    far = rng(4).normal(size=(10, curve.dim)) * 1e6
    X = np.concatenate([box_points(curve, t, 0, 60), near, on, far])
    e = f.evaluate(X, t)
    assert np.all(np.isfinite(e.psi))
    # eq. (24) is solved in closed form: |Psi| = v_r up to a few roundings (1e-9 relative
    # leaves room for the ~1e-11 geometric error in T*, D feeding Psi_S).
    np.testing.assert_allclose(norm(e.psi), f.v_r, rtol=1e-9)
    # eq. (22): psi = eta (Psi_G + Psi_H) + Psi_T, term by term (a few roundings).
    np.testing.assert_allclose(e.psi, e.eta[:, None] * (e.convergence + e.traversal) + e.feedforward,
                               rtol=0, atol=1e-12 * f.v_r)


@pytest.mark.parametrize("name, curve, t", ALL_CASES, ids=[c[0] for c in ALL_CASES])
def test_lemma2_and_lemma5(name, curve, t):
    """Lemma 2: T*.D = 0; Lemma 5: |Psi_G + Psi_H| = 1; Psi_G is along -D/D with norm G(D)."""
    kf = 1.8
    f = field_for(curve, ArctanGain(kf))
    X = box_points(curve, t, 5, 80)
    e = f.evaluate(X, t)
    assert not e.at_end.any()
    # Lemma 2 is the optimality condition solved to |delta s| ~ 1e-11: |T.D| <= ~1e-11 (1 + D)
    # times the curve's speed/curvature scale; 1e-9 (1 + D) is a safe bound.
    assert np.all(np.abs(np.einsum("ij,ij->i", e.tangent, e.distance_vector)) <= 1e-9 * (1 + e.distance))
    # Unit tangent (Def. 3): normalization is exact to a few ulps.
    np.testing.assert_allclose(norm(e.tangent), 1.0, rtol=1e-14)
    # Lemma 5: G^2 + H^2 = 1 and Psi_G _|_ Psi_H (up to the 1e-11 error of Lemma 2).
    np.testing.assert_allclose(norm(e.convergence + e.traversal), 1.0, rtol=1e-10)
    # Components of eqs. (19)-(20) from D with the gain formula (independent of the code).
    np.testing.assert_allclose(norm(e.convergence), arctan_G(e.distance, kf), rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(e.convergence, -arctan_G(e.distance, kf)[:, None] * unit(e.distance_vector),
                               rtol=0, atol=1e-13)
    np.testing.assert_allclose(e.traversal, arctan_H(e.distance, kf)[:, None] * e.tangent, rtol=0, atol=1e-9)
    # D = |x - x*| and x* on the curve.
    np.testing.assert_allclose(e.distance, norm(X - e.closest_point), rtol=1e-14)
    np.testing.assert_allclose(e.closest_point, curve.evaluate(e.s, t), rtol=0, atol=1e-12 * (1 + norm(X).max()))


@pytest.mark.parametrize("name, curve, t", ALL_CASES, ids=[c[0] for c in ALL_CASES])
def test_eta_is_positive_root_of_eq23(name, curve, t):
    f = field_for(curve)
    X = box_points(curve, t, 6, 60)
    e = f.evaluate(X, t)
    S, T = e.convergence + e.traversal, e.feedforward
    a = np.einsum("ij,ij->i", S, S)
    b = np.einsum("ij,ij->i", S, T)
    c = np.einsum("ij,ij->i", T, T) - f.v_r**2
    # eq. (23) assumes |Psi_S| = 1 (Lemma 5), which the computed parts satisfy to ~1e-11
    # (Lemma 2's residual); so its residual eta^2 + 2 (Psi_S.Psi_T) eta + (|Psi_T|^2 - v_r^2)
    # is ~|a - 1| eta^2 <~ 1e-10 v_r^2.
    np.testing.assert_allclose(a, 1.0, rtol=0, atol=1e-10)
    np.testing.assert_allclose(e.eta**2 + 2 * b * e.eta + c, 0.0, rtol=0, atol=1e-10 * f.v_r**2)
    # The same quadratic with the computed |Psi_S|^2 holds to a few roundings of O(v_r^2).
    np.testing.assert_allclose(a * e.eta**2 + 2 * b * e.eta + c, 0.0, rtol=0, atol=1e-13 * f.v_r**2)
    # The positive root (eq. 24); the other root -b - sqrt(b^2 - c) is negative. Eq. (24)
    # vs the root with the computed a differ by ~|a - 1|: 1e-10.
    assert np.all(e.eta > 0)
    np.testing.assert_allclose(e.eta, -b + np.sqrt(b**2 - c), rtol=1e-10)
    assert np.all(-b - np.sqrt(b**2 - c) < 0)
    if curve.is_static:
        np.testing.assert_array_equal(e.feedforward, 0.0)
        np.testing.assert_allclose(e.eta, f.v_r, rtol=1e-10)  # eq. (24) with Psi_T = 0 (and |a - 1|)


@pytest.mark.parametrize("times", [np.linspace(0.0, 40.0, 5), np.array([100.0, 150.0, 192.0])])
def test_lemma6_eta_bounds_deforming_saddle(times):
    """Lemma 6: v_r - v_m <= eta <= v_r + v_m, pointwise with |Psi_T| and with v_m."""
    f = field_for(SADDLE, ArctanGain(1.8), v_r=2.1)
    etas, ffs = [], []
    for k, t in enumerate(times):
        e = f.evaluate(box_points(SADDLE, t, 10 + k, 60), t)
        etas.append(e.eta)
        ffs.append(norm(e.feedforward))
    eta, ff = np.concatenate(etas), np.concatenate(ffs)
    assert ff.max() > 0.0
    # The proof's inequalities hold pointwise with |Psi_T(x)|; slack 1e-10 v_r because
    # |Psi_S| = 1 holds to ~1e-11 (see test_eta_is_positive_root_of_eq23).
    assert np.all(np.abs(eta - f.v_r) <= ff + 1e-10 * f.v_r)
    v_m = ff.max()
    assert np.all((f.v_r - v_m - 1e-10 * f.v_r <= eta) & (eta <= f.v_r + v_m + 1e-10 * f.v_r))
    # v_m of Assumption 3 from analysis.local_speed over the same times. It is a max over
    # the curve's coarse samples (spacing ds = 2 pi / 1024), which can undershoot the true
    # max by max|f''| ds^2 / 8 ~ 5e-6 |f''|; |f''| <~ 10 v_m here: slack 1e-4 v_m.
    v_m_curve = local_speed(SADDLE, times)
    assert v_m_curve < f.v_r
    assert v_m <= v_m_curve * (1 + 1e-4)
    assert np.all((f.v_r - v_m_curve * (1 + 1e-4) <= eta) & (eta <= f.v_r + v_m_curve * (1 + 1e-4)))


# ----------------------------------------------------------------------------------------
# Closed form: the circle
# ----------------------------------------------------------------------------------------

@pytest.mark.parametrize("reverse", [False, True])
@pytest.mark.parametrize("kf", [0.5, 1.8])
def test_circle_closed_form(reverse, kf):
    f = VectorField(CIRCLE, v_r=1.7, gain=ArctanGain(kf), reverse=reverse)
    X = points_around(C0, R0, 20, 60)
    e = f.evaluate(X)
    psi_G, psi_H, rad, tang, Dsig = circle_parts(X, C0, R0, kf, clockwise=reverse)
    # Geometric quantities: error ~1e-11 from the refinement of s*.
    np.testing.assert_allclose(e.distance, np.abs(Dsig), rtol=0, atol=1e-10)
    np.testing.assert_allclose(e.closest_point, C0 + R0 * rad, rtol=0, atol=1e-10)
    np.testing.assert_allclose(e.distance_vector, Dsig[:, None] * rad, rtol=0, atol=1e-10)
    np.testing.assert_allclose(e.tangent, tang, rtol=0, atol=1e-10)
    np.testing.assert_allclose(e.convergence, psi_G, rtol=0, atol=1e-10)
    np.testing.assert_allclose(e.traversal, psi_H, rtol=0, atol=1e-10)
    np.testing.assert_allclose(e.eta, 1.7, rtol=1e-10)  # static: eta = v_r / |Psi_S|, |Psi_S| = 1 to ~1e-11
    np.testing.assert_allclose(e.psi, 1.7 * (psi_G + psi_H), rtol=0, atol=1e-10)
    # Counter-clockwise (default) means a positive angular component; clockwise negative.
    cross = rad[:, 0] * e.psi[:, 1] - rad[:, 1] * e.psi[:, 0]
    assert np.all(cross < 0) if reverse else np.all(cross > 0)
    # Inside the circle the field points outwards, outside inwards.
    radial = np.einsum("ij,ij->i", e.psi, rad)
    assert np.all(np.sign(radial) == -np.sign(Dsig))


def test_circle_closed_form_rational_gain_3d():
    """The circle in the plane z = 0 of R^3, seen from points above it, with RationalGain."""
    kf = 0.8
    f = VectorField(circle(1.5, (0.0, 0.0, 0.0)), v_r=0.9, gain=RationalGain(kf))
    X = np.concatenate([points_around(np.zeros(2), 1.5, 21, 30), rng(22).uniform(-2, 2, (30, 1))], axis=1)
    e = f.evaluate(X)
    rho = norm(X[:, :2])
    foot = np.concatenate([1.5 * X[:, :2] / rho[:, None], np.zeros((30, 1))], axis=1)
    Dvec = X - foot
    D = norm(Dvec)
    tang = np.stack([-X[:, 1] / rho, X[:, 0] / rho, np.zeros(30)], axis=-1)
    G, H = D / np.hypot(D, kf), kf / np.hypot(D, kf)
    # ~1e-11 geometric error of the refinement, as above.
    np.testing.assert_allclose(e.distance, D, rtol=0, atol=1e-10)
    np.testing.assert_allclose(e.psi, 0.9 * (-G[:, None] * Dvec / D[:, None] + H[:, None] * tang), rtol=0, atol=1e-10)


# ----------------------------------------------------------------------------------------
# Feedforward (eq. 21) closed forms and the three ways to compute it
# ----------------------------------------------------------------------------------------

FF_VARIANTS = [
    ("analytic-dr_dt", MOVING, "auto", 1e-10),  # exact dr/dt, ~1e-11 error in T*
    # dr/dt by central differences with step 2^-17 s (~cbrt(eps)): exact for a linear
    # motion up to rounding eps |r| / cbrt(eps) ~ 1e-10; dr/ds likewise.
    ("fd-dr_dt", MOVING_FD, "auto", 1e-9),
    # Sec. VI-A re-solve at t +- 2^-13: closest points carry ~1e-12 noise, divided by 2.4e-4.
    ("resolve", MOVING, "resolve", 1e-7),
    ("resolve-fd", MOVING_FD, "resolve", 1e-7),
    # 400-point periodic cubic spline of a circle: tangent error ~ R (2 pi/400)^3 / 24 ~ 3e-7,
    # which tilts Pi_T w by the same relative amount: 5e-6 absolute for |w| = 0.36.
    ("sampled-moving", MOVING_SAMPLED, "auto", 5e-6),
]


@pytest.mark.parametrize("name, curve, mode, tol", FF_VARIANTS, ids=[v[0] for v in FF_VARIANTS])
def test_feedforward_translating_circle(name, curve, mode, tol):
    """Psi_T = Pi_T w = w - T (T.w) for a circle translating with velocity w."""
    t = 1.7
    c = C0 + W * t
    f = VectorField(curve, v_r=1.0, gain=ArctanGain(1.0), feedforward=mode)
    X = points_around(c, R0, 30, 40)
    e = f.evaluate(X, t)
    _, _, rad, tang, Dsig = circle_parts(X, c, R0, 1.0)
    expected = W - tang * (tang @ W)[:, None]
    np.testing.assert_allclose(e.feedforward, expected, rtol=0, atol=tol)
    # The full field then follows eq. (24) with this Psi_T.
    np.testing.assert_allclose(norm(e.psi), 1.0, rtol=1e-9)
    # Lemma 4 / eq. (21): Psi_T has no tangential part.
    np.testing.assert_allclose(np.einsum("ij,ij->i", e.feedforward, e.tangent), 0.0, atol=tol)


def test_feedforward_variants_agree():
    t = 1.7
    X = points_around(C0 + W * t, R0, 31, 30)
    ref = VectorField(MOVING, 1.0, ArctanGain(1.0)).evaluate(X, t)
    for curve, mode, tol in [(MOVING_FD, "auto", 1e-9), (MOVING, "resolve", 1e-7),
                             (MOVING_FD, "resolve", 1e-7), (MOVING_SAMPLED, "auto", 5e-6),
                             (MOVING_SAMPLED, "resolve", 5e-6)]:
        e = VectorField(curve, 1.0, ArctanGain(1.0), feedforward=mode).evaluate(X, t)
        # Same budgets as in test_feedforward_translating_circle; psi inherits them
        # through eta (|d eta / d Psi_T| <= 2 for |Psi_S| = 1).
        np.testing.assert_allclose(e.feedforward, ref.feedforward, rtol=0, atol=tol)
        np.testing.assert_allclose(e.psi, ref.psi, rtol=0, atol=4 * tol)


# Budgets: dr/dt exact or by central differences (~1e-10), the re-solve (~1e-8, see
# FF_VARIANTS), the 400-point spline (tangent ~3e-7 relative, times |dr/dt| <~ 1): 5e-6.
FF_TOL = {"fd": 1e-7, "analytic": 1e-7, "sampled": 5e-6}


@pytest.mark.parametrize("mode", ["auto", "resolve"])
@pytest.mark.parametrize("kind, curve", GROWING_VARIANTS, ids=[v[0] for v in GROWING_VARIANTS])
def test_feedforward_growing_circle_is_radial(kind, curve, mode):
    """R(t) = R0 + a t: the closest point moves outwards at rate a: Psi_T = a radial."""
    t = 0.5
    f = VectorField(curve, 1.0, ArctanGain(1.0), feedforward=mode)
    X = points_around(np.zeros(2), GROW_R0 + GROW_A * t, 32, 40)
    e = f.evaluate(X, t)
    np.testing.assert_allclose(e.feedforward, GROW_A * unit(X), rtol=0, atol=FF_TOL[kind])
    # Spline position error ~ R h^4 / 384 ~ 1e-10; analytic curves ~1e-11.
    np.testing.assert_allclose(e.distance, np.abs(norm(X) - (GROW_R0 + GROW_A * t)), atol=1e-9)
    np.testing.assert_allclose(norm(e.psi), 1.0, rtol=1e-9)


@pytest.mark.parametrize("mode", ["auto", "resolve"])
@pytest.mark.parametrize("kind, curve", ROTATING_VARIANTS, ids=[v[0] for v in ROTATING_VARIANTS])
def test_feedforward_rotating_circle_vanishes(kind, curve, mode):
    """A circle spinning about its centre moves only along itself: Pi_T removes it all
    (the remark after Assumption 3)."""
    t = 2.0
    f = VectorField(curve, 1.0, ArctanGain(1.0), feedforward=mode)
    X = points_around(np.zeros(2), SPIN_R, 33, 40)
    e = f.evaluate(X, t)
    # |dr/dt| = 1.05 is entirely tangential; what is left is the error budget FF_TOL.
    tol = FF_TOL[kind]
    np.testing.assert_allclose(e.feedforward, 0.0, atol=tol)
    np.testing.assert_allclose(e.eta, 1.0, atol=2 * tol)  # eq. (24) with Psi_T ~ 0
    # The field is then the static circle's field (the traversal does not speed up).
    psi_G, psi_H, *_ = circle_parts(X, np.zeros(2), SPIN_R, 1.0)
    np.testing.assert_allclose(e.psi, psi_G + psi_H, atol=2 * tol)


def test_reverse_on_moving_curve_keeps_feedforward():
    """Psi_T = Pi_T dD/dt does not depend on the direction of travel; Psi_H flips."""
    t = 1.7
    X = points_around(C0 + W * t, R0, 35, 30)
    a = VectorField(MOVING, 1.0, ArctanGain(1.0)).evaluate(X, t)
    b = VectorField(MOVING, 1.0, ArctanGain(1.0), reverse=True).evaluate(X, t)
    # The same closest points: identical geometry up to the ~1e-11 refinement error.
    np.testing.assert_allclose(b.feedforward, a.feedforward, atol=1e-12)
    np.testing.assert_allclose(b.traversal, -a.traversal, atol=1e-12)
    np.testing.assert_allclose(b.convergence, a.convergence, atol=1e-12)
    np.testing.assert_allclose(norm(b.psi), 1.0, rtol=1e-9)
    _, _, _, tang, _ = circle_parts(X, C0 + W * t, R0, 1.0, clockwise=True)
    np.testing.assert_allclose(b.tangent, tang, atol=1e-10)


def test_unnormalized_field_is_eq10():
    """normalized=False: psi = v_r (Psi_G + Psi_H) + Psi_T (eq. 10 with eta = v_r)."""
    t, v_r, kf = 1.7, 0.8, 1.3
    c = C0 + W * t
    f = VectorField(MOVING, v_r=v_r, gain=ArctanGain(kf), normalized=False)
    X = points_around(c, R0, 34, 40)
    e = f.evaluate(X, t)
    psi_G, psi_H, _, tang, _ = circle_parts(X, c, R0, kf)
    ff = W - tang * (tang @ W)[:, None]
    # Closed form of every term: ~1e-11 geometric error.
    np.testing.assert_allclose(e.psi, v_r * (psi_G + psi_H) + ff, rtol=0, atol=1e-10)
    np.testing.assert_array_equal(e.eta, v_r)
    # Its norm is not v_r in general (the sum of eq. 10 is not normalized).
    assert np.ptp(norm(e.psi)) > 1e-3


# ----------------------------------------------------------------------------------------
# Prop. 2 along integrated trajectories: dP/dt = -eta G D (eq. 30)
# ----------------------------------------------------------------------------------------

DT = 1e-3
HORIZON = 2.0


def integrate_rk4(field, x0, dt=DT, horizon=HORIZON):
    """Classical RK4 for x' = Psi(x, t); returns t, x, D, eta, |psi| at every step."""
    steps = int(round(horizon / dt))
    x = np.array(x0, dtype=float)
    ts, xs, Ds, etas, speeds, amb = [], [], [], [], [], []
    t = 0.0
    for k in range(steps + 1):
        t = k * dt
        e = field.evaluate(x, t)
        ts.append(t)
        xs.append(x.copy())
        Ds.append(float(e.distance))
        etas.append(float(e.eta))
        speeds.append(float(norm(e.psi)))
        amb.append(bool(e.ambiguous))
        k1 = e.psi
        k2 = field(x + 0.5 * dt * k1, t + 0.5 * dt)
        k3 = field(x + 0.5 * dt * k2, t + 0.5 * dt)
        k4 = field(x + dt * k3, t + dt)
        x = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return dict(t=np.array(ts), x=np.array(xs), D=np.array(Ds), eta=np.array(etas),
                speed=np.array(speeds), ambiguous=np.array(amb))


PAPER_RUNS = {
    # Sec. VI-C2 (eq. 55): v_r = 2.1 m/s, kf = 1.8 1/m, x(0) = [-4.8, -4.9, 4.3] m.
    "deforming_saddle": (SADDLE, 2.1, 1.8, [-4.8, -4.9, 4.3]),
    # Sec. VI-C1 (eq. 54): v_r = 1.2 m/s, kf = 2.0 1/m, x(0) = [-8.2, -16.1, 4.7] m.
    "figure_eight": (EIGHT, 1.2, 2.0, [-8.2, -16.1, 4.7]),
}


@pytest.fixture(scope="module", params=list(PAPER_RUNS), ids=list(PAPER_RUNS))
def paper_run(request):
    curve, v_r, kf, x0 = PAPER_RUNS[request.param]
    field = VectorField(curve, v_r=v_r, gain=ArctanGain(kf))
    return dict(curve=curve, v_r=v_r, kf=kf, field=field, **integrate_rk4(field, x0))


def test_prop2_dP_dt_equals_minus_eta_G_D(paper_run):
    D, eta, kf = paper_run["D"], paper_run["eta"], paper_run["kf"]
    assert not paper_run["ambiguous"].any()  # Assumption 4 along the run
    P = 0.5 * D**2
    # Five-point central difference of P along the trajectory: truncation DT^4/30 |P^(5)|
    # ~ 3e-14 |P^(5)|, negligible; the RK4 local error DT^5 |x^(5)| is below 1e-14. The
    # closest-point noise ~1e-12 relative in D (2e-12 P in P) is amplified by
    # 18/(12 DT) = 1.5e3: 3e-9 max(P). Plus 1e-9 of |dP/dt| for the rounding of eta G D.
    dP = (-P[4:] + 8 * P[3:-1] - 8 * P[1:-3] + P[:-4]) / (12 * DT)
    rhs = -(eta * arctan_G(D, kf) * D)[2:-2]  # eq. (30), G from its formula
    tol = 3e-9 * P.max() + 1e-9 * np.abs(rhs).max()
    assert np.max(np.abs(dP - rhs)) <= tol
    # The plain central difference agrees to its truncation DT^2/6 |P'''|, with
    # |P'''| <~ 10 v_r^3 here (P'' = O(v_r^2), one more derivative brings a rate ~ v_r kf).
    dP2 = (P[2:] - P[:-2]) / (2 * DT)
    assert np.max(np.abs(dP2 - (-(eta * arctan_G(D, kf) * D)[1:-1]))) <= DT**2 / 6 * 10 * paper_run["v_r"] ** 3


def test_prop2_distance_decreases(paper_run):
    D, t = paper_run["D"], paper_run["t"]
    v_r, kf, curve = paper_run["v_r"], paper_run["kf"], paper_run["curve"]
    assert D[0] > 1.0  # the paper's initial conditions are far from the curves
    assert np.all(np.diff(D) < 0)
    # eq. (31): dD/dt <= -(v_r - v_m) G(D), with v_m over the run's times; central
    # differences of D (error DT^2/6 |D'''| <~ 1e-6 v_r) against the bound, slack 1e-5.
    v_m = local_speed(curve, np.linspace(t[0], t[-1], 5)) * (1 + 1e-4)
    dD = (D[2:] - D[:-2]) / (2 * DT)
    assert np.all(dD <= -(v_r - v_m) * arctan_G(D[1:-1], kf) + 1e-5)
    # Along the way the command keeps its norm (Problem 1).
    np.testing.assert_allclose(paper_run["speed"], v_r, rtol=1e-9)
    assert np.all(np.isfinite(paper_run["x"]))


# ----------------------------------------------------------------------------------------
# Invariance to the parametrization (Sec. II) and the direction of travel
# ----------------------------------------------------------------------------------------

def _ell(s):
    return EC + np.stack([EA * np.cos(s), EB * np.sin(s)], axis=-1)


def _ell_s(s):
    return np.stack([-EA * np.sin(s), EB * np.cos(s)], axis=-1)


def _ell_ss(s):
    return np.stack([-EA * np.cos(s), -EB * np.sin(s)], axis=-1)


def _phi(u):  # monotone reparametrization of [0, 2 pi]: phi' = 1 + 0.3 cos u >= 0.7
    return u + 0.3 * np.sin(u)


def _dphi(u):
    return 1.0 + 0.3 * np.cos(u)


def _ddphi(u):
    return -0.3 * np.sin(u)


REPARAM = ParametricCurve(
    lambda u, t: _ell(_phi(u)),
    dr_ds=lambda u, t: _ell_s(_phi(u)) * _dphi(u)[:, None],  # chain rule
    d2r_ds2=lambda u, t: _ell_ss(_phi(u)) * _dphi(u)[:, None] ** 2 + _ell_s(_phi(u)) * _ddphi(u)[:, None],
)
REVERSED = ParametricCurve(
    lambda u, t: _ell(-u), dr_ds=lambda u, t: -_ell_s(-u), d2r_ds2=lambda u, t: _ell_ss(-u),
)


def _ellipse_points(k, count):
    X = EC + rng(k).uniform(-1, 1, (count, 2)) * np.array([2 * EA, 2 * EB])
    # Off the medial axis (the segment |x| <= (a^2 - b^2)/a of the major axis), where the
    # closest point jumps; 0.05 keeps every point well inside U.
    return X[np.abs(X[:, 1] - EC[1]) > 0.05]


@pytest.mark.parametrize("reverse", [False, True])
def test_field_invariant_to_reparametrization(reverse):
    X = _ellipse_points(40, 80)
    a = VectorField(ELLIPSE, 1.4, ArctanGain(1.1), reverse=reverse).evaluate(X)
    b = VectorField(REPARAM, 1.4, ArctanGain(1.1), reverse=reverse).evaluate(X)
    # Same geometry, different s*: closest point, D and T* agree to the ~1e-11 refinement
    # error of each; psi is O(1): 1e-9.
    np.testing.assert_allclose(b.closest_point, a.closest_point, atol=1e-9)
    np.testing.assert_allclose(b.tangent, a.tangent, atol=1e-9)
    np.testing.assert_allclose(b.psi, a.psi, atol=1e-9)
    np.testing.assert_allclose(_phi(b.s) % TWO_PI, a.s, atol=1e-9)


def test_reversed_parametrization_is_reverse_true():
    X = _ellipse_points(41, 80)
    fwd = VectorField(ELLIPSE, 1.4, ArctanGain(1.1))
    rev = VectorField(ELLIPSE, 1.4, ArctanGain(1.1), reverse=True)
    flipped = VectorField(REVERSED, 1.4, ArctanGain(1.1))
    a, b, c = fwd.evaluate(X), rev.evaluate(X), flipped.evaluate(X)
    # Geometry is shared: ~1e-11 refinement error; psi is O(1): 1e-9.
    np.testing.assert_allclose(c.psi, b.psi, atol=1e-9)
    np.testing.assert_allclose(c.tangent, -a.tangent, atol=1e-9)
    # Only the traversal term changes sign (static curve: eta = v_r).
    np.testing.assert_allclose(b.convergence, a.convergence, atol=1e-12)
    np.testing.assert_allclose(b.traversal, -a.traversal, atol=1e-12)
    np.testing.assert_allclose(b.psi, 1.4 * (a.convergence - a.traversal), atol=1e-12)


def test_sampled_ellipse_matches_parametric():
    """A dense point sequence of the ellipse gives (nearly) the same field (Sec. VI-A)."""
    u = np.linspace(0.0, TWO_PI, 2000, endpoint=False)
    sampled = SampledCurve(_ell(u))
    X = _ellipse_points(42, 60)
    a = VectorField(ELLIPSE, 1.0, ArctanGain(1.0)).evaluate(X)
    b = VectorField(sampled, 1.0, ArctanGain(1.0)).evaluate(X)
    # Periodic cubic spline through 2000 points: position error ~ h^4 ~ 1e-11, tangent
    # error ~ h^3 |r''''| / 24 with h = 2 pi a / 2000 ~ 1e-2: ~1e-7; 1e-6 is safe.
    np.testing.assert_allclose(b.distance, a.distance, atol=1e-8)
    np.testing.assert_allclose(b.psi, a.psi, atol=1e-6)


# ----------------------------------------------------------------------------------------
# Assumption 3 broken: the curve moves faster than the robot
# ----------------------------------------------------------------------------------------

FAST_W = np.array([2.5, 0.0])
FAST = ParametricCurve(
    lambda s, t: FAST_W * t + np.stack([np.cos(s), np.sin(s)], axis=-1),
    dr_ds=lambda s, t: np.stack([-np.sin(s), np.cos(s)], axis=-1),
    dr_dt=lambda s, t: np.broadcast_to(FAST_W, (s.shape[0], 2)).copy(),
)


def test_fast_curve_raises_with_local_speed_and_v_r():
    f = VectorField(FAST, v_r=1.5, gain=ArctanGain(1.0))
    # (3, 0) has its closest point at s = 0, where T = (0, 1) _|_ w: |Pi_T w| = |w| = 2.5.
    X = np.array([[3.0, 0.0], [0.0, 3.0], [-2.0, 0.5]])
    with pytest.raises(AssumptionError) as info:
        f.evaluate(X, 0.0)
    msg = str(info.value)
    assert re.search(r"\b2\.5\b", msg), msg
    assert re.search(r"v_r\s*=\s*1\.5\b", msg), msg
    assert isinstance(info.value, ValueError)
    with pytest.raises(AssumptionError, match=r"2\.5"):
        f(X[:1], 0.0)
    with pytest.raises(AssumptionError):
        f.jacobian(X, 0.0)


def test_fast_curve_saturate():
    v_r = 1.5
    f = VectorField(FAST, v_r=v_r, gain=ArctanGain(1.0), on_fast_curve="saturate")
    ang = np.linspace(0, TWO_PI, 73)
    X = 2.0 * np.stack([np.cos(ang), np.sin(ang)], axis=-1)
    e = f.evaluate(X, 0.0)
    tang = np.stack([-np.sin(ang), np.cos(ang)], axis=-1)
    ff = FAST_W - tang * (tang @ FAST_W)[:, None]
    local = norm(ff)  # |Pi_T w| = 2.5 |cos(angle)|
    assert np.all(np.isfinite(e.psi)) and np.all(np.isfinite(e.eta))
    # |psi| = v_r in both regimes (eq. 24 where it has a root, saturation elsewhere).
    np.testing.assert_allclose(norm(e.psi), v_r, rtol=1e-9)
    clear = np.abs(local - v_r) > 1e-6  # away from the boundary |Pi_T w| = v_r
    np.testing.assert_array_equal(e.saturated[clear], (local >= v_r)[clear])
    assert e.saturated.any() and (~e.saturated).any()
    sat = e.saturated
    # Saturated command: all the speed along Psi_T (~1e-11 error of T*).
    np.testing.assert_allclose(e.psi[sat], v_r * unit(ff[sat]), atol=1e-9)
    np.testing.assert_allclose(e.feedforward, ff, atol=1e-10)


def test_fast_curve_saturate_jacobian():
    """Where saturated, Psi = v_r Psi_T/|Psi_T|: its jacobian too matches central differences."""
    f = VectorField(FAST, v_r=1.5, gain=ArctanGain(1.0), on_fast_curve="saturate")
    ang = np.linspace(0.1, 6.2, 12)
    X = 2.0 * np.stack([np.cos(ang), np.sin(ang)], axis=-1)
    e = f.evaluate(X, 0.3)
    assert e.saturated.any() and (~e.saturated).any()
    J, _ = f.jacobian(X, 0.3)
    # FD budget of test_jacobian_matches_central_differences.
    np.testing.assert_allclose(J, fd_jacobian(f, X, 0.3), rtol=0, atol=1e-6 * max(1.0, np.abs(J).max()))


# ----------------------------------------------------------------------------------------
# D = 0: points on the curve
# ----------------------------------------------------------------------------------------

@pytest.mark.parametrize("name, curve", [("circle", CIRCLE), ("ellipse", ELLIPSE), ("figure_eight", EIGHT),
                                         ("trefoil", TREFOIL)])
def test_on_curve_psi_is_v_r_tangent(name, curve):
    s = np.linspace(*curve.s_range, 37)[:-1]
    X = curve.evaluate(s)
    f = field_for(curve, v_r=1.3)
    e = f.evaluate(X)
    assert np.all(np.isfinite(e.psi)) and np.all(np.isfinite(e.convergence))
    # Up to the ~1e-11 refinement error the points are on the curve: D ~ 0, Psi_G = -G(D)
    # D/D ~ G'(0) D ~ 1e-11.
    assert np.all(e.distance <= 1e-10)
    assert np.all(norm(e.convergence) <= 1e-10)
    T = unit(curve.derivative(s))
    np.testing.assert_allclose(e.tangent, T, atol=1e-10)
    np.testing.assert_allclose(e.psi, 1.3 * T, atol=1e-9)


def test_exactly_zero_distance_gives_finite_field():
    """D = 0 exactly: r(0) = (1, 0) is exact in floating point, so x = (1, 0) is on the curve.

    Psi_G = -G(D) D/D is 0/0 there; eq. (19)'s limit is 0 (G(0) = 0), Sec. VI-A.
    """
    f = VectorField(circle(1.0), v_r=2.0, gain=ArctanGain(1.0))
    e = f.evaluate(np.array([1.0, 0.0]))
    assert e.distance == 0.0
    np.testing.assert_array_equal(e.convergence, 0.0)
    np.testing.assert_allclose(e.psi, [0.0, 2.0], atol=1e-15)
    np.testing.assert_array_equal(e.distance_vector, 0.0)
    J, dt = f.jacobian(np.array([1.0, 0.0]))
    assert np.all(np.isfinite(J)) and np.all(dt == 0)


def test_on_moving_curve_psi():
    """On a moving curve: Psi_G = 0, Psi_H = T*, and psi = eta T* + Psi_T with |psi| = v_r."""
    t = 1.7
    s = np.linspace(0, TWO_PI, 25)[:-1]
    X = MOVING.evaluate(s, t)
    e = VectorField(MOVING, 1.0, ArctanGain(1.0)).evaluate(X, t)
    T = np.stack([-np.sin(s), np.cos(s)], axis=-1)
    ff = W - T * (T @ W)[:, None]
    # eq. (24) with Psi_S = T _|_ Psi_T: eta = sqrt(v_r^2 - |Psi_T|^2); ~1e-11 geometric error.
    eta = np.sqrt(1.0 - norm(ff) ** 2)
    assert np.all(norm(e.convergence) <= 1e-10)
    np.testing.assert_allclose(e.psi, eta[:, None] * T + ff, atol=1e-10)


# ----------------------------------------------------------------------------------------
# Points not in U: choosing by the previous command (Sec. III, item 3)
# ----------------------------------------------------------------------------------------

def test_ellipse_centre_tie_chooses_candidate_closest_to_prev():
    """The ellipse's centre has two closest points (0, +-b); prev picks the branch."""
    a, b, kf, v_r = 2.0, 1.0, 1.0, 1.0
    f = VectorField(ellipse(a, b), v_r, ArctanGain(kf))
    centre = np.zeros(2)
    e0 = f.evaluate(centre)
    assert e0.ambiguous
    np.testing.assert_allclose(e0.distance, b, atol=1e-12)
    # The two candidate fields: the limits of psi from (0, +-eps), each with a unique
    # closest point; by eq. (40) they are v_r (-H, G) and v_r (H, -G) with G = G(b).
    eps = 1e-9
    up, down = f(np.array([0.0, eps])), f(np.array([0.0, -eps]))
    G, H = arctan_G(b, kf), arctan_H(b, kf)
    # The displaced points differ from the centre by eps: psi changes by O(eps).
    np.testing.assert_allclose(up, v_r * np.array([-H, G]), atol=1e-8)
    np.testing.assert_allclose(down, v_r * np.array([H, -G]), atol=1e-8)
    for ang in np.linspace(0, TWO_PI, 13)[:-1] + 0.1:
        p = np.array([np.cos(ang), np.sin(ang)])
        best = up if p @ up > p @ down else down
        e = f.evaluate(centre, prev=p)
        assert e.ambiguous
        np.testing.assert_allclose(e.psi, best, atol=1e-8)
        np.testing.assert_allclose(norm(e.psi), v_r, rtol=1e-12)
    # Batched prev, broadcast against a batch of the same point.
    P = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
    e = f.evaluate(np.zeros((4, 2)), prev=P)
    expected = np.array([down if p @ down > p @ up else up for p in P])
    np.testing.assert_allclose(e.psi, expected, atol=1e-8)


def test_figure_eight_centre_tie_eq40():
    """Sec. VI-C1: over (0, 0) the eight passes at heights h0 +- c3; x_P = (0, 0, h0) is
    equidistant (D = c3) from r(pi/2) = (0, 0, 6) and r(3 pi/2) = (0, 0, 4). Eq. (40) gives
    the two possible vectors; prev picks the one closest to it."""
    v_r, kf = 1.2, 2.0
    f = VectorField(EIGHT, v_r, ArctanGain(kf))
    x_P = np.array([0.0, 0.0, 5.0])
    G, H = arctan_G(1.0, kf), arctan_H(1.0, kf)
    # r'(pi/2) = (-6, -6, 0), r'(3 pi/2) = (6, -6, 0); D = x_P - x* = (0, 0, -+1).
    up = v_r * np.array([-H / np.sqrt(2), -H / np.sqrt(2), G])
    down = v_r * np.array([H / np.sqrt(2), -H / np.sqrt(2), -G])
    e = f.evaluate(x_P)
    assert e.ambiguous
    np.testing.assert_allclose(e.distance, 1.0, atol=1e-12)
    # Either candidate without prev; closed forms to a few roundings (x* exact to ~1e-11).
    assert min(np.abs(e.psi - up).max(), np.abs(e.psi - down).max()) <= 1e-10
    for p in (up, down, np.array([1.0, 0.0, -0.2]), np.array([-1.0, 0.3, 0.0])):
        best = up if p @ up > p @ down else down
        np.testing.assert_allclose(f.evaluate(x_P, prev=p).psi, best, atol=1e-10)
    # The limits from either side (each with a unique closest point) are those vectors;
    # eps = 1e-9 moves psi by O(eps).
    np.testing.assert_allclose(f(x_P + [0, 0, 1e-9]), up, atol=1e-8)
    np.testing.assert_allclose(f(x_P - [0, 0, 1e-9]), down, atol=1e-8)


def test_prev_does_not_change_points_in_U():
    f = VectorField(ELLIPSE, 1.0, ArctanGain(1.0))
    X = _ellipse_points(50, 20)  # generic points: a unique closest point
    a = f.evaluate(X)
    b = f.evaluate(X, prev=-a.psi)
    np.testing.assert_array_equal(b.psi, a.psi)


@pytest.mark.parametrize("deg", [0.0, 90.0, 180.0, 250.0])
def test_circle_centre_tie_follows_prev(deg):
    R, kf, v_r = 1.0, 1.0, 1.0
    f = VectorField(circle(R), v_r, ArctanGain(kf))
    p = np.array([np.cos(np.radians(deg)), np.sin(np.radians(deg))])
    # At the centre, the candidate x* = R (cos th, sin th) gives (eq. 40)
    # psi(th) = v_r [G (cos th, sin th) + H (-sin th, cos th)]: the direction th + beta,
    # beta = atan2(H, G). Every direction is a possible value; the closest to p is p itself,
    # reached by th = angle(p) - beta, the unique closest point of centre + eps (cos th, sin th).
    G, H = arctan_G(R, kf), arctan_H(R, kf)
    th = np.radians(deg) - np.arctan2(H, G)
    # eps = 1e-6: psi moves by ~eps |J| (|J| ~ 1 here), and the closest point's direction
    # x/|x| is computed to ~1e-16/eps (g(s) = -x.r'(s) is O(eps)): 5e-6.
    displaced = f(1e-6 * np.array([np.cos(th), np.sin(th)]))
    np.testing.assert_allclose(displaced, v_r * p, atol=5e-6)
    e = f.evaluate(np.zeros(2), prev=p)
    assert e.ambiguous
    # A candidate set resolved to the coarse sample spacing (2 pi/1024) would be within
    # one spacing of the best direction; allow 2.
    angle = np.arccos(np.clip(e.psi @ p / v_r, -1, 1))
    assert angle <= 2 * TWO_PI / 1024, np.degrees(angle)


# ----------------------------------------------------------------------------------------
# Open curves: the segment from (0, 0) to (10, 0)
# ----------------------------------------------------------------------------------------

SEG_KF, SEG_VR = 0.7, 1.3


def fade_profile(u):
    """phi(u) = u (2 - u) on [0, 1], 1 beyond: the traversal's weight before the final end."""
    u = np.clip(u, 0.0, 1.0)
    return u * (2.0 - u)


# The default zone before each end: 5 % of the parameter range, here the last 0.5 m.
SEG_ZONE = 0.05 * 10.0


def test_segment_beyond_end_points_at_endpoint():
    f = VectorField(SEGMENT, SEG_VR, ArctanGain(SEG_KF))
    X = np.array([[12.0, 1.0], [15.0, -3.0], [10.5, 0.0], [10.0, 4.0], [11.0, 1e-3]])
    e = f.evaluate(X)
    end = np.array([10.0, 0.0])
    assert e.at_end.all()
    np.testing.assert_allclose(e.closest_point, np.broadcast_to(end, X.shape), atol=1e-12)
    np.testing.assert_allclose(e.distance, norm(X - end), rtol=1e-13)
    # No traversal past the end, and eta = v_r (static): psi = v_r G(D) (x* - x)/|x* - x|.
    D = norm(X - end)
    np.testing.assert_allclose(e.psi, SEG_VR * arctan_G(D, SEG_KF)[:, None] * unit(end - X), atol=1e-12)
    # ... and on the end point itself the command vanishes (static curve).
    e_end = f.evaluate(end)
    assert e_end.at_end and np.all(np.isfinite(e_end.psi))
    np.testing.assert_allclose(e_end.psi, 0.0, atol=1e-12)


def test_segment_beyond_start():
    f = VectorField(SEGMENT, SEG_VR, ArctanGain(SEG_KF))
    X = np.array([[-2.0, 1.0], [-3.0, -4.0], [-1.0, 0.0], [-0.5, 2.0], [-20.0, 0.3]])
    e = f.evaluate(X)
    assert not e.at_end.any()
    np.testing.assert_allclose(e.closest_point, 0.0, atol=1e-12)
    np.testing.assert_allclose(norm(e.psi), SEG_VR, rtol=1e-12)
    assert np.all(e.psi[:, 0] > 0.0)  # positive component along the segment's direction
    # Static: psi is along Psi_S = -G(D) D/D + H(D) e_x, rescaled to v_r (closed form).
    D = norm(X)
    S = -arctan_G(D, SEG_KF)[:, None] * unit(X) + arctan_H(D, SEG_KF)[:, None] * np.array([1.0, 0.0])
    np.testing.assert_allclose(e.psi, SEG_VR * unit(S), atol=1e-12)
    # On the start point itself (D = 0 exactly) the robot sets off along the segment.
    np.testing.assert_allclose(f(np.zeros(2)), [SEG_VR, 0.0], atol=1e-15)


def test_segment_interior_closed_form():
    f = VectorField(SEGMENT, SEG_VR, ArctanGain(SEG_KF))
    X = np.array([[3.0, 2.0], [7.0, -0.5], [0.5, 1e-4], [9.9, -3.0], [5.0, 0.0], [2.5, 1e3], [9.7, 0.4]])
    e = f.evaluate(X)
    y = X[:, 1]
    D = np.abs(y)
    # The traversal fades over the last SEG_ZONE: weight phi((10 - x) / SEG_ZONE); eta = v_r.
    w = fade_profile((10.0 - X[:, 0]) / SEG_ZONE)
    expected = SEG_VR * np.stack([w * arctan_H(D, SEG_KF), -arctan_G(D, SEG_KF) * np.sign(y)], axis=-1)
    # The foot of the perpendicular is (x, 0): ~1e-11 refinement error along the segment.
    np.testing.assert_allclose(e.closest_point, np.stack([X[:, 0], 0 * y], axis=-1), atol=1e-10)
    np.testing.assert_allclose(e.psi, expected, atol=1e-10)
    assert not e.at_end.any()


def test_segment_reverse_ends_at_start():
    f = VectorField(SEGMENT, SEG_VR, ArctanGain(SEG_KF), reverse=True)
    X = np.array([[-2.0, 1.0], [12.0, 1.0], [4.0, 1.0]])
    e = f.evaluate(X)
    np.testing.assert_array_equal(e.at_end, [True, False, False])
    np.testing.assert_allclose(e.psi[0], SEG_VR * arctan_G(norm(X[0]), SEG_KF) * unit(-X[0]), atol=1e-12)
    np.testing.assert_allclose(norm(e.psi[1:]), SEG_VR, rtol=1e-12)
    assert e.psi[1, 0] < 0 and e.psi[2, 0] < 0  # travelling towards decreasing x


# ----------------------------------------------------------------------------------------
# jacobian: dPsi/dx against central differences; dPsi/dt identity
# ----------------------------------------------------------------------------------------

_U300 = np.linspace(0.0, TWO_PI, 300, endpoint=False)
SAMPLED_DEFORMING = SampledCurve(lambda t: np.stack([2 * np.cos(_U300) + 0.1 * t,
                                                      np.sin(_U300) * (1 + 0.05 * t)], axis=-1))
NUMERIC_PARAMETRIC = ParametricCurve(lambda s, t: np.stack([2 * np.cos(s), np.sin(s) + 0.3 * np.sin(2 * s)], axis=-1))

H_FD = 1e-4
# Central differences with step h = 1e-4: truncation h^2 |Psi'''| / 6 ~ 2e-9 |Psi'''|
# (|Psi'''| <~ 10 for these curves and gains away from the singular set) and the field's
# own noise ~1e-11 (closest point refined to 1e-12 (s1 - s0)) divided by h: ~1e-7.
# So 1e-6 (times max(1, |J|)) for curves with analytic derivatives.
JAC_CASES = [
    ("circle", CIRCLE, 0.0, 1e-6),
    ("figure_eight", EIGHT, 0.0, 1e-6),
    ("trefoil", TREFOIL, 0.0, 1e-6),
    ("saddle", SADDLE, 5.0, 1e-6),
    ("translating", MOVING, 1.7, 1e-6),
    ("segment", SEGMENT, 0.0, 1e-6),  # open: points beyond both ends included
    # d2r/ds2 by central differences with step eps^(1/4) (s1 - s0): ~1e-8 relative
    # error in the curvature term, plus the same FD budget: 5e-6.
    ("parametric-numeric", NUMERIC_PARAMETRIC, 0.0, 5e-6),
    # The library itself differentiates numerically (step ~1e-6 scale): its noise
    # ~1e-11 / 4e-6 ~ 3e-6, plus the spline's ~1e-7 smoothness error: 2e-5.
    ("sampled-moving", SAMPLED_DEFORMING, 1.0, 2e-5),
]


def fd_jacobian(field, X, t, h=H_FD):
    n = X.shape[-1]
    cols = []
    for j in range(n):
        step = np.zeros(n)
        step[j] = h
        cols.append((field(X + step, t) - field(X - step, t)) / (2 * h))
    return np.stack(cols, axis=-1)  # [..., i, j] = dPsi_i / dx_j


@pytest.mark.parametrize("size", [1e-5, 1e4])
def test_numeric_jacobian_of_a_small_or_large_moving_sequence_scales_exactly(size):
    """Scaling space by ``size`` with ``v_r`` and the gain's length scaled alike maps the
    field onto itself: ``Psi'(size x, t) = size Psi(x, t)``, so ``J'(size x) = J(x)``. The
    numeric jacobian of a moving point sequence must honour that at any size (its step
    follows the curve's size, not 1 m: a curve 1e-5 across was differentiated over 10 %
    of itself)."""
    def scene(k):
        curve = SampledCurve(lambda t: k * np.stack([2 * np.cos(_U300) + 0.1 * t,
                                                     np.sin(_U300) * (1 + 0.05 * t)], axis=-1))
        return VectorField(curve, v_r=1.3 * k, gain=ArctanGain(1.2 / k))

    X = np.array([[2.3, 0.1], [0.4, 1.6], [-2.5, -0.3]])
    J_unit, _ = scene(1.0).jacobian(X, 1.0)
    J_scaled, _ = scene(size).jacobian(size * X, 1.0)
    # Both numeric, each with its own ~2e-5 budget (see JAC_CASES' sampled-moving).
    assert np.allclose(J_scaled, J_unit, rtol=0, atol=5e-5 * max(1.0, np.abs(J_unit).max()))


@pytest.mark.parametrize("name, curve, t, tol", JAC_CASES, ids=[c[0] for c in JAC_CASES])
def test_jacobian_matches_central_differences(name, curve, t, tol):
    f = VectorField(curve, v_r=1.3, gain=ArctanGain(1.2))
    X = box_points(curve, t, 60, 24, spread=1.2)
    X = X[well_inside_U(f, X, t, margin=1e-2)][:12]
    assert X.shape[0] >= 8
    J, dPdt = f.jacobian(X, t)
    assert J.shape == X.shape + (curve.dim,) and dPdt.shape == X.shape
    Jn = fd_jacobian(f, X, t)
    scale = np.maximum(1.0, np.abs(Jn).max(axis=(-2, -1)))
    assert np.all(np.abs(J - Jn).max(axis=(-2, -1)) <= tol * scale), np.abs(J - Jn).max()
    # The rows of J are orthogonal to psi: |Psi| is constant, so d|Psi|^2/dx = 2 J^T psi = 0
    # (except where the traversal fades before an open curve's end, the last 5 % of s).
    psi = f(X, t)
    s0, s1 = curve.s_range
    constant = curve.closed | (f.evaluate(X, t).s < s1 - 0.05 * (s1 - s0))
    assert constant.sum() >= 6
    assert np.all(np.abs(np.einsum("...i,...ij->...j", psi, J))[constant] <= 10 * tol * scale[constant, None])


@pytest.mark.parametrize("name, curve, t", [("figure_eight", EIGHT, 0.0), ("saddle", SADDLE, 5.0)])
def test_jacobian_unnormalized_and_reverse(name, curve, t):
    for kw in (dict(normalized=False), dict(reverse=True), dict(gain=RationalGain(0.7))):
        gain = kw.pop("gain", ArctanGain(1.2))
        f = VectorField(curve, v_r=1.3, gain=gain, **kw)
        X = box_points(curve, t, 61, 16, spread=1.2)
        X = X[well_inside_U(f, X, t, margin=1e-2)][:6]
        J, _ = f.jacobian(X, t)
        Jn = fd_jacobian(f, X, t)
        # Same FD budget as test_jacobian_matches_central_differences.
        np.testing.assert_allclose(J, Jn, rtol=0, atol=1e-6 * max(1.0, np.abs(Jn).max()))


def test_jacobian_shapes():
    f = VectorField(EIGHT, v_r=1.2, gain=ArctanGain(2.0))
    for shape in [(3,), (4, 3), (2, 5, 3), (0, 3)]:
        X = 2.0 + rng(62).normal(size=shape)
        J, dt = f.jacobian(X)
        assert J.shape == shape[:-1] + (3, 3) and dt.shape == shape
    X = 2.0 + rng(63).normal(size=(2, 5, 3))
    J, _ = f.jacobian(X)
    J1, _ = f.jacobian(X[1, 3])
    np.testing.assert_allclose(J[1, 3], J1, rtol=1e-14, atol=1e-15)
    np.testing.assert_array_equal(f.jacobian(X)[1], 0.0)  # static: dPsi/dt = 0


@pytest.mark.parametrize("curve", [MOVING, MOVING_FD], ids=["analytic", "fd"])
def test_jacobian_time_derivative_translating_circle(curve):
    """Psi(x, t) = F(x - c(t)) with c' = w, so dPsi/dt = -J w (chain rule)."""
    t = 1.7
    f = VectorField(curve, v_r=1.0, gain=ArctanGain(1.0))
    X = points_around(C0 + W * t, R0, 64, 20)
    J, dPdt = f.jacobian(X, t)
    # dPsi/dt by central differences with step 1e-4 s: truncation 1e-8/6 |w|^3 |F'''| ~ 1e-10,
    # noise ~1e-11 / 1e-4 = 1e-7; J is accurate to ~1e-9 (1e-6 with FD d2r/ds2): 1e-6.
    np.testing.assert_allclose(dPdt, -J @ W, rtol=0, atol=1e-6)
    # Independent check by central differences of the field in t with another step,
    # h = 1e-3: truncation h^2/6 |w|^3 |d3F| ~ 1e-8, noise 1e-11/h ~ 1e-8.
    h = 1e-3
    np.testing.assert_allclose(dPdt, (f(X, t + h) - f(X, t - h)) / (2 * h), rtol=0, atol=1e-6)


def test_jacobian_circle_closed_form():
    """For the static circle psi = v_r (-G(r-R) e_r + H(r-R) e_th) in polar form; its jacobian
    in cartesian coordinates follows from d e_r = e_th dth, d e_th = -e_r dth, dth = e_th.dx / r."""
    kf, v_r = 1.0, 1.0
    f = VectorField(CIRCLE, v_r, ArctanGain(kf))
    X = points_around(C0, R0, 65, 20, rmin=1.1, rmax=3.0)  # outside: D = r - R > 0
    d = X - C0
    r = norm(d)
    er = d / r[:, None]
    eth = np.stack([-er[:, 1], er[:, 0]], axis=-1)
    D = r - R0
    G = arctan_G(D, kf)
    H = arctan_H(D, kf)
    dG = (2 / np.pi) * kf / (1 + (kf * D) ** 2)
    dH = -G * dG / H
    # psi = v_r (-G e_r + H e_th); d psi = v_r [(-G' e_r + H' e_th) (e_r.dx) + (-G e_th - H e_r) (e_th.dx)/r]
    col_r = -dG[:, None] * er + dH[:, None] * eth
    col_t = (-G[:, None] * eth - H[:, None] * er) / r[:, None]
    J_ref = v_r * (col_r[:, :, None] * er[:, None, :] + col_t[:, :, None] * eth[:, None, :])
    J, _ = f.jacobian(X)
    # Analytic on both sides; ~1e-11 geometric error in D, e_r: 1e-9.
    np.testing.assert_allclose(J, J_ref, rtol=0, atol=1e-9)


# ----------------------------------------------------------------------------------------
# Shape rule and vectorization contract
# ----------------------------------------------------------------------------------------

SHAPE_CASES = [("circle", CIRCLE, 0.0), ("saddle", SADDLE, 12.0), ("segment", SEGMENT, 0.0),
               ("sampled-moving", MOVING_SAMPLED, 1.0)]


@pytest.mark.parametrize("name, curve, t", SHAPE_CASES, ids=[c[0] for c in SHAPE_CASES])
def test_batch_equals_loop(name, curve, t):
    f = field_for(curve)
    X = box_points(curve, t, 70, 12)
    batch = f.evaluate(X, t)
    for i in range(X.shape[0]):
        one = f.evaluate(X[i], t)
        for k in FieldSample.__dataclass_fields__:
            np.testing.assert_array_equal(getattr(batch, k)[i], getattr(one, k), err_msg=k)
    np.testing.assert_array_equal(f(X, t), batch.psi)


@pytest.mark.parametrize("shape", [(2,), (5, 2), (3, 4, 2), (1, 1, 2), (0, 2), (2, 0, 2)])
def test_fieldsample_shapes(shape):
    f = VectorField(MOVING, 1.0, ArctanGain(1.0))
    X = C0 + 3 * rng(71).uniform(-1, 1, shape)
    e = f.evaluate(X, 0.3)
    lead = shape[:-1]
    for k in ("psi", "convergence", "traversal", "feedforward", "distance_vector", "closest_point", "tangent"):
        assert getattr(e, k).shape == shape, k
    for k in ("eta", "distance", "s", "ambiguous", "at_end", "saturated"):
        assert getattr(e, k).shape == lead, k
        assert isinstance(getattr(e, k), np.ndarray), k
    for k in ("ambiguous", "at_end", "saturated"):
        assert getattr(e, k).dtype == bool
    assert f(X, 0.3).shape == shape
    if X.size:
        flat = f(X.reshape(-1, 2), 0.3).reshape(shape)
        np.testing.assert_array_equal(f(X, 0.3), flat)


def test_single_point_distance_is_0d():
    e = VectorField(CIRCLE, 1.0, ArctanGain(1.0)).evaluate([4.0, 1.0])
    assert e.distance.shape == () and e.eta.shape == () and e.psi.shape == (2,)
    # Lists, tuples and integer arrays are points too; t may be an int or a numpy scalar.
    f = VectorField(CIRCLE, 1.0, ArctanGain(1.0))
    np.testing.assert_array_equal(f((4, 1)), f(np.array([4.0, 1.0])))
    np.testing.assert_array_equal(f(np.array([4, 1]), 0), f([4.0, 1.0], np.float64(0.0)))


def test_input_not_modified():
    f = VectorField(MOVING, 1.0, ArctanGain(1.0))
    X = points_around(C0, R0, 72, 5)
    X0 = X.copy()
    P = -X.copy()
    f.evaluate(X, 0.2, prev=P)
    f.jacobian(X, 0.2)
    np.testing.assert_array_equal(X, X0)
    np.testing.assert_array_equal(P, -X0)


# ----------------------------------------------------------------------------------------
# Bad input
# ----------------------------------------------------------------------------------------

@pytest.mark.parametrize("v_r", [0.0, -1.0, np.nan, np.inf])
def test_bad_v_r(v_r):
    with pytest.raises(ValueError, match="v_r"):
        VectorField(CIRCLE, v_r=v_r, gain=ArctanGain(1.0))


@pytest.mark.parametrize("v_r", ["1.0", None, [1.0]])
def test_v_r_wrong_type(v_r):
    with pytest.raises((TypeError, ValueError), match="v_r"):
        VectorField(CIRCLE, v_r=v_r, gain=ArctanGain(1.0))


@pytest.mark.parametrize("gain, exc, match", [
    (lambda D: 2 * np.tanh(D), ValueError, "G-type"),  # values above 1
    (lambda D: np.cos(D), ValueError, "G-type"),  # G(0) = 1
    (lambda D: np.minimum(D, 0.3), ValueError, "G-type"),  # not strictly increasing
    ("arctan", TypeError, "gain"),
    (1.8, TypeError, "gain"),
    (None, TypeError, "gain"),
])
def test_bad_gain(gain, exc, match):
    with pytest.raises(exc, match=match):
        VectorField(CIRCLE, v_r=1.0, gain=gain)


def test_callable_gain_is_accepted_and_used():
    f = VectorField(CIRCLE, v_r=1.0, gain=np.tanh)
    X = points_around(C0, R0, 73, 10)
    e = f.evaluate(X)
    # The field's convergence term has norm G(D) = tanh(D) (eq. 19), a few roundings.
    np.testing.assert_allclose(norm(e.convergence), np.tanh(e.distance), rtol=1e-13)


@pytest.mark.parametrize("x", [np.zeros(3), np.zeros((4, 3)), np.zeros((2, 1)), np.zeros(()), 5.0, np.zeros((2, 0))])
def test_x_wrong_dimension(x):
    f = VectorField(CIRCLE, 1.0, ArctanGain(1.0))
    with pytest.raises(ValueError, match=r"\bx\b"):
        f(x)
    with pytest.raises(ValueError, match=r"\bx\b"):
        f.jacobian(x)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_x_not_finite(bad):
    f = VectorField(CIRCLE, 1.0, ArctanGain(1.0))
    X = np.array([[3.0, 1.0], [bad, 0.0]])
    with pytest.raises(ValueError, match=r"\bx\b.*finite"):
        f.evaluate(X)
    with pytest.raises(ValueError, match=r"\bx\b.*finite"):
        f.jacobian(X)


def test_x_not_numeric():
    f = VectorField(CIRCLE, 1.0, ArctanGain(1.0))
    with pytest.raises(TypeError, match=r"\bx\b"):
        f("1, 2")
    with pytest.raises((TypeError, ValueError), match=r"\bx\b"):
        f([[1.0, 2.0], [3.0]])


@pytest.mark.parametrize("t, exc", [(np.nan, ValueError), (np.inf, ValueError), (-np.inf, ValueError),
                                    (np.array([0.0, 1.0]), ValueError), (np.zeros((1,)), ValueError),
                                    ("0", TypeError), (None, TypeError)])
def test_bad_t(t, exc):
    f = VectorField(SADDLE, 2.1, ArctanGain(1.8))
    x = np.array([1.0, 2.0, 3.0])
    with pytest.raises(exc, match=r"\bt\b"):
        f(x, t)
    with pytest.raises(exc, match=r"\bt\b"):
        f.jacobian(x, t)


@pytest.mark.parametrize("prev", [np.zeros(3), np.zeros((2, 2)), np.zeros((3, 3))])
def test_prev_incompatible_shape_names_prev(prev):
    f = VectorField(ELLIPSE, 1.0, ArctanGain(1.0))
    with pytest.raises(ValueError, match="prev"):
        f.evaluate(np.zeros((3, 2)), prev=prev)


def test_prev_incompatible_shape_raises():
    f = VectorField(ELLIPSE, 1.0, ArctanGain(1.0))
    for prev in (np.zeros(3), np.zeros((2, 2)), np.zeros((3, 3))):
        with pytest.raises(ValueError):
            f.evaluate(np.zeros((3, 2)), prev=prev)


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_prev_not_finite(bad):
    f = VectorField(ELLIPSE, 1.0, ArctanGain(1.0))
    with pytest.raises(ValueError, match="prev"):
        f.evaluate(np.zeros(2), prev=[1.0, bad])


@pytest.mark.parametrize("option, value, valid", [
    ("on_fast_curve", "clip", ("raise", "saturate")),
    ("on_fast_curve", "RAISE", ("raise", "saturate")),
    ("on_fast_curve", None, ("raise", "saturate")),
    ("feedforward", "analytic", ("auto", "resolve")),
    ("feedforward", "", ("auto", "resolve")),
])
def test_unknown_option_lists_valid_ones(option, value, valid):
    with pytest.raises(ValueError, match=option) as info:
        VectorField(CIRCLE, 1.0, ArctanGain(1.0), **{option: value})
    for v in valid:
        assert repr(v) in str(info.value) or v in str(info.value)


@pytest.mark.parametrize("curve", [None, np.zeros((10, 2)), lambda s, t: s, "circle"])
def test_curve_not_a_curve(curve):
    with pytest.raises(TypeError, match="curve"):
        VectorField(curve, 1.0, ArctanGain(1.0))


@pytest.mark.parametrize("kw, match", [(dict(time_step=0.0), "time_step"), (dict(time_step=np.nan), "time_step"),
                                       (dict(tie_tolerance=-1.0), "tie_tolerance"),
                                       (dict(max_candidates=0), "max_candidates")])
def test_bad_numeric_options(kw, match):
    with pytest.raises(ValueError, match=match):
        VectorField(CIRCLE, 1.0, ArctanGain(1.0), **kw)


# ----------------------------------------------------------------------------------------
# Property tests: random ellipses, random points
# ----------------------------------------------------------------------------------------

_pos = st.floats(0.3, 5.0)
_coord = st.floats(-3.0, 3.0)


@settings(max_examples=25, deadline=None)
@given(a=_pos, b=_pos, cx=_coord, cy=_coord, kf=st.floats(0.1, 5.0), v_r=st.floats(0.1, 10.0),
       reverse=st.booleans(), seed=st.integers(0, 2**32 - 1))
def test_property_random_ellipses(a, b, cx, cy, kf, v_r, reverse, seed):
    curve = ellipse(a, b, (cx, cy))
    f = VectorField(curve, v_r=v_r, gain=ArctanGain(kf), reverse=reverse)
    g = np.random.default_rng(seed)
    X = np.array([cx, cy]) + g.uniform(-3, 3, (16, 2)) * max(a, b)
    e = f.evaluate(X)
    assert np.all(np.isfinite(e.psi)) and np.all(np.isfinite(e.eta))
    # Same budgets as test_norm_is_v_r_everywhere and test_lemma2_and_lemma5.
    np.testing.assert_allclose(norm(e.psi), v_r, rtol=1e-9)
    np.testing.assert_allclose(norm(e.convergence + e.traversal), 1.0, rtol=1e-10)
    assert np.all(np.abs(np.einsum("ij,ij->i", e.tangent, e.distance_vector)) <= 1e-9 * (1 + e.distance) * max(a, b))
    # The distance is the true one: no sample of a dense sampling is closer, ...
    pts = curve.evaluate(np.linspace(0, TWO_PI, 4001))
    dense = np.min(np.linalg.norm(X[:, None, :] - pts[None], axis=-1), axis=1)
    assert np.all(e.distance <= dense + 1e-12)
    # ... and the nearest sample is at most delta = half a spacing (arc speed <= max(a, b))
    # from x*, so dense^2 <= D^2 + delta^2 (1 + kappa_max D), kappa_max = max(a,b)/min(a,b)^2.
    delta = 0.5 * TWO_PI / 4000 * max(a, b)
    kappa = max(a, b) / min(a, b) ** 2
    assert np.all(dense**2 <= e.distance**2 + 1.01 * delta**2 * (1 + kappa * e.distance) + 1e-12)


@settings(max_examples=25, deadline=None)
@given(a=_pos, b=_pos, wx=st.floats(-1, 1), wy=st.floats(-1, 1), speed=st.floats(0.0, 0.95),
       v_r=st.floats(0.5, 5.0), t=st.floats(-10.0, 10.0), seed=st.integers(0, 2**32 - 1))
def test_property_translating_ellipses(a, b, wx, wy, speed, v_r, t, seed):
    """A translating ellipse with |w| < v_r: |psi| = v_r, Lemma 5, Psi_T = Pi_T w, Lemma 6."""
    w = np.array([wx, wy])
    w = speed * v_r * w / max(np.linalg.norm(w), 1e-12) if np.linalg.norm(w) > 1e-6 else np.zeros(2)
    curve = ParametricCurve(
        lambda s, tt: w * tt + np.stack([a * np.cos(s), b * np.sin(s)], axis=-1),
        dr_ds=lambda s, tt: np.stack([-a * np.sin(s), b * np.cos(s)], axis=-1),
        dr_dt=lambda s, tt: np.broadcast_to(w, (s.shape[0], 2)).copy(),
        static=False,
    )
    f = VectorField(curve, v_r=v_r, gain=ArctanGain(1.0))
    g = np.random.default_rng(seed)
    X = w * t + g.uniform(-3, 3, (16, 2)) * max(a, b)
    e = f.evaluate(X, t)
    assert np.all(np.isfinite(e.psi))
    np.testing.assert_allclose(norm(e.psi), v_r, rtol=1e-9)
    np.testing.assert_allclose(norm(e.convergence + e.traversal), 1.0, rtol=1e-10)
    T = e.tangent
    # Psi_T = w - T (T.w) with T* accurate to ~1e-11.
    np.testing.assert_allclose(e.feedforward, w - T * (T @ w)[:, None], atol=1e-12 * (1 + v_r))
    v_m = np.linalg.norm(w)  # the max of |Pi_T w| over the ellipse (T _|_ w somewhere)
    # Lemma 6; slack 1e-10 v_r for |Psi_S| = 1 holding to ~1e-11 (see eq. 23 test).
    assert np.all((v_r - v_m - 1e-10 * v_r <= e.eta) & (e.eta <= v_r + v_m + 1e-10 * v_r))
