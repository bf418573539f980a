"""G-type gains (Def. 5) and H (Def. 6), checked against their formulas and the theory.

Every expected value below is computed independently of the library (closed-form
formulas, series expansions, central differences, ``numpy.arctanh`` ...), never copied
from the library's own output.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from curvefield import ArctanGain, CustomGain, RationalGain
from curvefield.gains import Gain

EPS = np.finfo(float).eps
KFS = (0.3, 1.0, 1.8, 7.5)
# Distances from far below to far above any robot's scale.
D_GEOM = np.geomspace(1e-6, 1e6, 121)


def arctan_formula(D, kf):
    return (2.0 / np.pi) * np.arctan(kf * D)


def rational_formula(D, kf):
    return D / np.sqrt(D**2 + kf**2)


GAINS = [ArctanGain(kf) for kf in KFS] + [RationalGain(kf) for kf in KFS]
GAIN_IDS = [f"arctan-{kf}" for kf in KFS] + [f"rational-{kf}" for kf in KFS]


# ----------------------------------------------------------------------------------------
# The formulas of Sec. III (Def. 5) and Def. 6
# ----------------------------------------------------------------------------------------

@pytest.mark.parametrize("kf", KFS)
def test_arctan_gain_matches_formula(kf):
    g = ArctanGain(kf)
    D = np.concatenate(([0.0], D_GEOM))
    # Same formula in double precision: agreement to a few ulps of values in [0, 1].
    np.testing.assert_allclose(g.G(D), arctan_formula(D, kf), rtol=4 * EPS, atol=0)
    # H = sqrt(1 - G^2) from the definition, in extended precision (longdouble where
    # available) so that the reference is not itself hit by cancellation near G = 1.
    Gl = (2.0 / np.pi) * np.arctan(np.longdouble(kf) * D.astype(np.longdouble))
    H_ref = np.sqrt((1 - Gl) * (1 + Gl)).astype(float)
    # Where G ~ 1 the reference's own cancellation error in 1 - G is ~eps_ld/(1-G);
    # the library's H is accurate to a few ulps; 1e-7 covers the reference at D = 1e6.
    np.testing.assert_allclose(g.H(D), H_ref, rtol=1e-7, atol=0)


@pytest.mark.parametrize("kf", KFS)
def test_rational_gain_matches_formula(kf):
    g = RationalGain(kf)
    D = np.concatenate(([0.0], D_GEOM))
    # Closed forms G = D/sqrt(D^2+kf^2), H = kf/sqrt(D^2+kf^2): a few ulps apart at most.
    np.testing.assert_allclose(g.G(D), rational_formula(D, kf), rtol=8 * EPS, atol=0)
    np.testing.assert_allclose(g.H(D), kf / np.sqrt(D**2 + kf**2), rtol=8 * EPS, atol=0)


@pytest.mark.parametrize("g", GAINS, ids=GAIN_IDS)
def test_gain_is_g_type(g):
    """Def. 5: G(0) = 0, values in [0, 1], strictly increasing (where not saturated)."""
    D = np.concatenate(([0.0], D_GEOM))
    G = g.G(D)
    assert G[0] == 0.0
    assert np.all((G >= 0.0) & (G <= 1.0))
    assert np.all(G[1:] > 0.0)
    unsaturated = G[:-1] < 1.0 - 1e-12
    assert np.all(np.diff(G)[unsaturated] > 0.0)


@pytest.mark.parametrize("g", GAINS, ids=GAIN_IDS)
def test_h_is_sqrt_one_minus_g_squared(g):
    """Def. 6: H = sqrt(1 - G^2), hence G^2 + H^2 = 1, and H(0) = 1."""
    D = np.concatenate(([0.0], D_GEOM))
    G, H = g.G(D), g.H(D)
    # G^2 + H^2 rounds to 1 within a few ulps.
    np.testing.assert_allclose(G**2 + H**2, 1.0, rtol=0, atol=8 * EPS)
    # Where G is not close to 1, sqrt(1 - G^2) has no cancellation: a few ulps.
    mask = G < 0.9
    np.testing.assert_allclose(H[mask], np.sqrt(1.0 - G[mask] ** 2), rtol=8 * EPS)
    assert H[0] == 1.0
    assert np.all(H >= 0.0) and np.all(np.diff(H) <= 0.0)


@pytest.mark.parametrize("g", GAINS, ids=GAIN_IDS)
def test_gain_methods_keep_shape(g):
    """Vectorized: an array of distances of any shape gives the same shape."""
    for D in (0.7, np.zeros((0,)), np.full((3, 4), 0.5), np.ones((2, 1, 5))):
        shape = np.shape(D)
        assert np.shape(g.G(D)) == shape
        assert np.shape(g.H(D)) == shape
        assert np.shape(g.dG(D)) == shape
        assert np.shape(g.dH(D)) == shape
    y = np.full((2, 3), 0.25)
    assert np.shape(g.inverse(y)) == (2, 3)


# ----------------------------------------------------------------------------------------
# Derivatives against central differences
# ----------------------------------------------------------------------------------------

def central(f, D, rel=1e-4):
    h = rel * D
    return (f(D + h) - f(D - h)) / (2 * h)


def fd_rtol(f_values, df, D, rel=1e-4):
    """Relative error bound of ``central`` with step ``h = rel D``.

    Truncation (h/D)^2 |D^2 f'''/f'| / 6 is below ~1e-8 for these smooth gains (the ratio
    is O(1)): budget 1e-7. Rounding: each value of f carries ~eps |f|, so the difference
    quotient carries ~eps |f| / h, relative to |f'|; times 4 for the two evaluations and
    the rounding of D +- h.
    """
    h = rel * D
    return 1e-7 + 4 * EPS * np.abs(f_values) / (h * np.abs(df))


@pytest.mark.parametrize("g", GAINS, ids=GAIN_IDS)
def test_dG_matches_central_differences(g):
    D = np.geomspace(1e-3, 1e3, 61)
    dG = g.dG(D)
    err = np.abs(dG - central(g.G, D)) / np.abs(dG)
    assert np.all(err <= fd_rtol(g.G(D), dG, D)), float(np.max(err / fd_rtol(g.G(D), dG, D)))
    assert np.all(dG > 0.0)


@pytest.mark.parametrize("g", GAINS, ids=GAIN_IDS)
def test_dH_matches_central_differences(g):
    D = np.geomspace(1e-3, 1e3, 61)
    dH = g.dH(D)
    err = np.abs(dH - central(g.H, D)) / np.abs(dH)
    # Same error budget as for dG (H is as smooth as G where H > 0).
    assert np.all(err <= fd_rtol(g.H(D), dH, D)), float(np.max(err / fd_rtol(g.H(D), dH, D)))
    # Chain rule of Def. 6: H' = -G G'/H, a few roundings apart.
    np.testing.assert_allclose(dH, -g.G(D) * g.dG(D) / g.H(D), rtol=1e-12)


@pytest.mark.parametrize("kf", KFS)
def test_dG_closed_forms(kf):
    D = np.concatenate(([0.0], D_GEOM))
    # d/dD (2/pi) atan(kf D) = (2/pi) kf / (1 + kf^2 D^2); d/dD D/sqrt(D^2+kf^2) =
    # kf^2/(D^2+kf^2)^(3/2): a few ulps.
    np.testing.assert_allclose(ArctanGain(kf).dG(D), (2 / np.pi) * kf / (1 + (kf * D) ** 2), rtol=8 * EPS)
    np.testing.assert_allclose(RationalGain(kf).dG(D), kf**2 / (D**2 + kf**2) ** 1.5, rtol=16 * EPS)


# ----------------------------------------------------------------------------------------
# Inverses (used by the tube radius of eq. 32/53)
# ----------------------------------------------------------------------------------------

def inverse_tolerance(g, D):
    """Relative error of D recovered from a rounded G(D): the condition number of G^-1.

    G(D) carries a rounding error ~eps G, which moves the inverse by eps G / G'(D);
    relative to D that is eps G/(D G'). Times 16 for the rounding inside G and G^-1.
    """
    return 16 * EPS * (1.0 + g.G(D) / (D * g.dG(D)))


@pytest.mark.parametrize("g", GAINS, ids=GAIN_IDS)
def test_inverse_of_gain_is_identity(g):
    D = D_GEOM
    y = g.G(D)
    keep = y < 1.0  # G(D) rounds to 1 only beyond any robot scale (none here)
    assert keep.all()
    err = np.abs(g.inverse(y) - D) / D
    assert np.all(err <= inverse_tolerance(g, D)), float(np.max(err / inverse_tolerance(g, D)))
    assert g.inverse(0.0) == 0.0


@pytest.mark.parametrize("kf", KFS)
def test_arctan_inverse_is_eq_53(kf):
    """Eq. (53): G^-1(y) = tan(pi y / 2) / kf for the arctan gain."""
    y = np.linspace(0.0, 0.999, 200)
    # Same closed form evaluated independently: a few ulps of tan's output.
    np.testing.assert_allclose(ArctanGain(kf).inverse(y), np.tan(np.pi * y / 2) / kf, rtol=8 * EPS, atol=0)


@pytest.mark.parametrize("kf", KFS)
def test_rational_inverse_closed_form(kf):
    y = np.linspace(0.0, 0.999, 200)
    # Solve y = D/sqrt(D^2+kf^2) for D: D = kf y / sqrt(1 - y^2). The reference's 1 - y^2
    # loses eps y^2/(1 - y^2) relative to cancellation (D gets half of it): a few ulps plus that.
    ref = kf * y / np.sqrt(1 - y**2)
    err = np.abs(RationalGain(kf).inverse(y) - ref)
    assert np.all(err <= (8 * EPS + EPS / (1 - y**2)) * ref)


@pytest.mark.parametrize("g", GAINS + [CustomGain(np.tanh)], ids=GAIN_IDS + ["custom-tanh"])
@pytest.mark.parametrize("y", [1.0, 1.5, -0.1, -1e-300, np.inf, np.nan])
def test_inverse_outside_unit_interval_raises(g, y):
    with pytest.raises(ValueError, match=r"\by\b"):
        g.inverse(y)
    with pytest.raises(ValueError, match=r"\by\b"):
        g.inverse(np.array([0.2, y]))


# ----------------------------------------------------------------------------------------
# H far from the curve (no cancellation in 1 - G)
# ----------------------------------------------------------------------------------------

@pytest.mark.parametrize("kf", [1.0, 1.8, 2.0])
@pytest.mark.parametrize("D", [1e8, 1e12, 1e16, 1e100])
def test_arctan_H_accurate_far_away(kf, D):
    """1 - G = (2/pi) atan(1/(kf D)) ~ 2/(pi kf D) and H = sqrt((1-G)(1+G)) ~ sqrt(2(1-G)).

    With u = 1/(kf D), atan(kf D) = pi/2 - atan(u), so eps_G = 1 - G = (2/pi)(u - u^3/3 + ...)
    exactly, and H = sqrt(eps_G (2 - eps_G)). At these D, G rounds to within ulps of 1,
    so a naive sqrt(1 - G^2) loses most (at D >= 1e16 all) of its digits.
    """
    g = ArctanGain(kf)
    u = 1.0 / (kf * D)
    one_minus_G = (2 / np.pi) * (u - u**3 / 3 + u**5 / 5)  # series: remainder u^7 is negligible
    H_series = math.sqrt(one_minus_G * (2.0 - one_minus_G))
    H = float(g.H(D))
    # Both sides are a handful of correctly rounded operations: 1e-13 relative.
    assert H == pytest.approx(H_series, rel=1e-13, abs=0)
    # Leading asymptotic term 2/sqrt(pi kf D); the next term is relatively ~ (1-G)/4 < 2e-9.
    assert H == pytest.approx(2.0 / math.sqrt(np.pi * kf * D), rel=1e-8, abs=0)
    assert H > 0.0
    assert float(g.dH(D)) <= 0.0 and np.isfinite(g.dH(D))


@pytest.mark.parametrize("kf", [1.0, 2.0])
def test_rational_H_accurate_far_away(kf):
    D = np.array([1e8, 1e12, 1e16, 1e100])
    # H = kf / sqrt(D^2 + kf^2) = kf/D (1 + (kf/D)^2)^(-1/2): relative correction < 1e-16.
    np.testing.assert_allclose(RationalGain(kf).H(D), kf / D, rtol=4 * EPS)


# ----------------------------------------------------------------------------------------
# CustomGain: a user's G-type function, checked at construction
# ----------------------------------------------------------------------------------------

@pytest.mark.parametrize("k", [0.5, 2.0])
def test_custom_gain_tanh_numeric_inverse_and_derivative(k):
    """G(D) = tanh(kD) is G-type; numeric G^-1 and G' must match arctanh(y)/k and k sech^2."""
    g = CustomGain(lambda D: np.tanh(k * D))
    assert isinstance(g, Gain)
    D = np.geomspace(1e-4, 10.0 / k, 50)
    np.testing.assert_allclose(g.G(D), np.tanh(k * D), rtol=2 * EPS)
    # H from Def. 6: sqrt(1 - tanh^2) = sech(kD). Where G < 0.999, 1 - G^2 > 2e-3, so the
    # cancellation in 1 - G^2 costs at most eps/2e-3 ~ 1e-13 relative: 1e-12.
    m = np.tanh(k * D) < 0.999
    np.testing.assert_allclose(g.H(D)[m], 1 / np.cosh(k * D[m]), rtol=1e-12)
    # Numeric derivative: central differences with step 1e-6 max(1, D): truncation
    # ~h^2 |G'''| ~ 1e-12 k^3, rounding eps/h ~ 2e-10; 1e-8 absolute (G' <= k <= 2).
    np.testing.assert_allclose(g.dG(D), k / np.cosh(k * D) ** 2, rtol=0, atol=1e-8)
    # Numeric inverse by bisection to float resolution: error ~ eps G / (D G'), the
    # conditioning of G^-1 (see inverse_tolerance); G < 1 - 1e-9 keeps it below 1e-6.
    y = np.tanh(k * D)
    mask = y < 1 - 1e-9
    inv = g.inverse(y[mask])
    ref = np.arctanh(y[mask]) / k
    err = np.abs(inv - ref) / ref
    assert np.all(err <= inverse_tolerance(g, D[mask]))
    np.testing.assert_allclose(g.inverse(np.array([0.0, 0.5, 0.9])), np.arctanh([0.0, 0.5, 0.9]) / k, rtol=1e-14)


@pytest.mark.parametrize("kf", [1e6, 1.0, 1e-6])
def test_custom_gain_numeric_derivative_scales_with_the_gain(kf):
    """G' by differences with a step relative to the gain's own length scale: a steep gain
    (kf = 1e6, a micrometre scale) used to get a step as wide as its whole rise (G'(0) off by
    21%). Closed form G' = (2/pi) kf / (1 + (kf D)^2); truncation ~1e-12, rounding ~1e-10 at
    the scale, up to ~1e-5 at 1e3 scales (G' small there)."""
    g = CustomGain(lambda D: 2.0 / np.pi * np.arctan(kf * D))
    D = np.array([0.0, 1e-7, 1e-5, 1e-3, 0.3, 1.0, 10.0, 1e3]) / kf
    np.testing.assert_allclose(g.dG(D), 2.0 / np.pi * kf / (1.0 + (kf * D) ** 2), rtol=1e-5)


def test_custom_gain_uses_given_inverse_and_derivative():
    g = CustomGain(np.tanh, inverse_function=np.arctanh, derivative=lambda D: 1 / np.cosh(D) ** 2)
    y = np.array([0.0, 0.1, 0.5, 0.99])
    # Exact functions passed through: only the final float conversion rounds.
    np.testing.assert_allclose(g.inverse(y), np.arctanh(y), rtol=2 * EPS)
    D = np.array([0.0, 0.3, 3.0])
    np.testing.assert_allclose(g.dG(D), 1 / np.cosh(D) ** 2, rtol=2 * EPS)


def test_custom_gain_accepts_other_g_types():
    """The paper's two examples and a saturating-but-increasing one are all G-type."""
    CustomGain(lambda D: arctan_formula(D, 1.8))
    CustomGain(lambda D: rational_formula(D, 0.5))
    CustomGain(lambda D: 1 - np.exp(-D))
    CustomGain(lambda D: D / (1 + D))


def test_custom_gain_may_stay_below_1():
    """Def. 5 asks for values in [0, 1], not for a limit of 1: G = 0.5 tanh(D) is G-type,
    with H = sqrt(1 - G^2) (Def. 6) and G^-1(y) = artanh(2 y) for y < 1/2."""
    from curvefield import AssumptionError, VectorField
    from curvefield.analysis import ultimate_bound
    from curvefield.curves import circle

    g = CustomGain(lambda D: 0.5 * np.tanh(D))
    D = np.array([0.0, 0.1, 1.0, 5.0, 40.0, 1e6])
    np.testing.assert_allclose(g.G(D), 0.5 * np.tanh(D), rtol=2 * EPS)
    np.testing.assert_allclose(g.H(D), np.sqrt(1.0 - 0.25 * np.tanh(D) ** 2), rtol=4 * EPS)
    y = np.array([0.0, 0.1, 0.25, 0.45])
    np.testing.assert_allclose(g.inverse(y), np.arctanh(2.0 * y), rtol=1e-13)
    with pytest.raises(ValueError, match="not reached"):
        g.inverse(0.6)
    # the tube of eq. (32) exists while Delta_u / (v_r - v_m) < sup G = 1/2
    assert ultimate_bound(g, 1.0, 0.0, 0.3) == pytest.approx(np.arctanh(0.6), rel=1e-13)
    with pytest.raises(AssumptionError, match="eq. 32"):
        ultimate_bound(g, 1.0, 0.0, 0.6)
    f = VectorField(circle(2.0), 1.5, g)
    X = np.array([[4.0, 0.0], [0.3, -0.2], [2.0, 2.0]])
    np.testing.assert_allclose(np.linalg.norm(f(X), axis=-1), 1.5, rtol=1e-12)  # eq. 24


@pytest.mark.parametrize("fn", [
    lambda D: np.sqrt(D) / (1.0 + np.sqrt(D)),                  # the example: slope sqrt(D)^-1 at 0
    lambda D: 2.0 / np.pi * np.arctan(3.0 * np.sqrt(D)),         # UAIBot's gain (alpha sqrt(D))
    lambda D: D**0.9 / (1.0 + D**0.9),                           # a milder power
    lambda D: 0.45 * np.tanh(D) + 0.025 * (np.cbrt(np.tanh(D - 1.0)) + np.cbrt(np.tanh(1.0))),  # cusp at D = 1
    lambda D: 0.45 * np.tanh(D) + 0.025 * (np.sign(D - 10.0) * np.sqrt(np.abs(np.tanh(D - 10.0)))
                                           + np.sqrt(np.tanh(10.0))),  # square-root cusp at D = 10
], ids=["sqrt-over-1-plus-sqrt", "atan-sqrt", "power-0.9", "cusp-cbrt-at-1", "cusp-sqrt-at-10"])
def test_custom_gain_rejects_a_gain_that_is_not_lipschitz(fn):
    """Def. 5 asks for a Lipschitz G (the comparison lemma of Prop. 2 needs it). Each of
    these is increasing, in [0, 1], with G(0) = 0, and has an unbounded slope somewhere."""
    D = np.geomspace(1e-6, 1e6, 200)
    g = fn(D)
    assert fn(np.zeros(1))[0] == 0.0 and np.all(np.diff(g) >= 0) and g.max() <= 1.0  # the other properties hold
    with pytest.raises(ValueError, match="Lipschitz"):
        CustomGain(fn)


@pytest.mark.parametrize("fn", [
    lambda D: 2.0 / np.pi * np.arctan(1e6 * D),   # steep (slope 6.4e5 at 0) but Lipschitz
    lambda D: 2.0 / np.pi * np.arctan(1e-6 * D),  # slow: never near 1 on the checked range
    lambda D: D / (D + 1e-3),
    lambda D: 1.0 - np.exp(-D),                   # cancellation near 0 (rounding ~1e-16 / D)
    lambda D: np.tanh(D) ** 2,                    # zero slope at 0
    lambda D: 0.3 * (1.0 - np.exp(-D)),
    lambda D: 0.5 * (np.tanh(50.0 * (D - 3.0)) + np.tanh(150.0)) / (1.0 + np.tanh(150.0)) + 0.01 * np.tanh(D),
], ids=["steep", "slow", "rational-small-k", "one-minus-exp", "tanh-squared", "below-1", "sharp-sigmoid"])
def test_custom_gain_accepts_lipschitz_gains(fn):
    CustomGain(fn)


@pytest.mark.parametrize(
    "fn, match",
    [
        (lambda D: 0.5 + 0.5 * np.tanh(D), r"G\(0\) must be 0"),
        (lambda D: np.tanh(D) + 1e-6, r"G\(0\) must be 0"),
        (lambda D: np.minimum(D, 0.5), "strictly increasing"),
        (lambda D: np.minimum(D, 1.0), "strictly increasing"),  # a plateau at 1 is still a plateau
        (lambda D: np.tanh(D) * np.exp(-D), "strictly increasing"),  # rises then falls
        (lambda D: np.sin(D) ** 2, "strictly increasing"),
        (lambda D: 2 * np.tanh(D), r"\[0, 1\]"),
        (lambda D: -np.tanh(D), r"\[0, 1\]"),
        (lambda D: np.where(D > 1, np.nan, np.tanh(D)), "non-finite"),
        (lambda D: np.where(D > 1, np.inf, np.tanh(D)), "non-finite"),
        (lambda D: 0.3, "vectorized"),
        (lambda D: np.tanh(D)[:5], "vectorized"),
        (lambda D: np.tanh(D)[:, None] * np.ones(2), "vectorized"),
    ],
    ids=["G0-half", "G0-offset", "flat", "flat-at-1", "rise-fall", "oscillating", "above-1", "negative",
         "nan", "inf", "scalar-output", "short-output", "2d-output"],
)
def test_custom_gain_rejects_non_g_type(fn, match):
    with pytest.raises((ValueError, TypeError), match=match):
        CustomGain(fn)


def test_custom_gain_rejects_scalar_only_function_by_name():
    with pytest.raises((ValueError, TypeError), match="vectorized"):
        CustomGain(lambda D: math.tanh(D))


@pytest.mark.parametrize("fn", [None, 3.0, "tanh", np.array([0.0, 0.5])])
def test_custom_gain_rejects_non_callable(fn):
    with pytest.raises(TypeError, match="callable"):
        CustomGain(fn)


@pytest.mark.parametrize("cls", [ArctanGain, RationalGain])
@pytest.mark.parametrize("kf", [0.0, -1.0, -1e-300, np.nan, np.inf, -np.inf])
def test_bad_kf_raises_naming_kf(cls, kf):
    with pytest.raises(ValueError, match="kf"):
        cls(kf)


@pytest.mark.parametrize("cls", [ArctanGain, RationalGain])
@pytest.mark.parametrize("kf", ["1.0", None, [1.0, 2.0]])
def test_kf_wrong_type_raises_naming_kf(cls, kf):
    with pytest.raises((TypeError, ValueError), match="kf"):
        cls(kf)


def test_gains_are_frozen_and_comparable():
    g = ArctanGain(2.0)
    with pytest.raises(AttributeError):
        g.kf = 3.0
    assert ArctanGain(2.0) == ArctanGain(2) and RationalGain(1.0) != ArctanGain(1.0)
    assert isinstance(ArctanGain(2).kf, float)
