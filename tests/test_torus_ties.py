"""Ties between torus replicas: ``rem(x_i - r_i, T_i) = T_i / 2`` (Appendix, eqs. 62-63).

After eq. (63) the paper names the second source of points outside U: where a coordinate
of ``x - r(s*)`` is at half its period, eq. (62) has two choices of the replica, so there
are two closest points. Where the tangent's ``i`` component vanishes the two are the same
``s`` on two replicas, and where it is small they are close in ``s``: the coarse stage
sees one candidate there. Expected values are closed forms (the line ``r = (s, 0)`` on
the 2-torus, whose singular set is the line ``x_2 = pi``; the field on either side, eq.
40) or an independent brute force (the joint-space curve of Sec. VI-E: the distance to
each of the two replicas by dense samples).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

from curvefield import ArctanGain, Guidance, ParametricCurve, SampledCurve, VectorField, closest_point
from curvefield._one_point import python_one_point
from curvefield.analysis import approachability, singular_constant, singular_points

TWO_PI = 2.0 * np.pi
EPS = np.finfo(float).eps


def _line_parametric():
    """The issue's line: r(s) = (s, 0) on the 2-torus, a user's function (numpy refinement)."""
    return ParametricCurve(lambda s, t: np.stack([s, 0 * s], -1), (0, TWO_PI), periods=(TWO_PI, TWO_PI))


def _line_sampled():
    """The same line through 64 points (a SampledCurve: the compiled kernel where numba is)."""
    u = np.linspace(0.0, TWO_PI, 64, endpoint=False)
    return SampledCurve(np.stack([u, 0 * u], -1), periods=(TWO_PI, TWO_PI))


LINES = {"parametric": _line_parametric, "sampled": _line_sampled}


def arctan_G(D, kf):
    return 2.0 / np.pi * np.arctan(kf * D)


# ----------------------------------------------------------------------------------------
# The closest point: both replicas are candidates, and tied
# ----------------------------------------------------------------------------------------

@pytest.mark.parametrize("make", LINES.values(), ids=LINES.keys())
def test_line_half_period_has_two_closest_points(make):
    """On x_2 = pi the points (x_1, 0) and (x_1, 2 pi) are both at distance pi."""
    line = make()
    x1 = np.array([1.0, 0.3, 2.5, 4.0, 6.0])
    X = np.stack([x1, np.full_like(x1, np.pi)], -1)
    p = closest_point(line, X)
    assert p.ambiguous.all()
    assert not p.continuum.any()
    np.testing.assert_allclose(p.distance, np.pi, rtol=0, atol=1e-12)
    for i in range(X.shape[0]):
        tied = p.tied[i]
        assert tied.sum() == 2
        # the same s (the point (x_1, 0)) on the two replicas: D = (0, +pi) and (0, -pi)
        s = p.candidates_s[i][tied]
        assert abs(s[1] - s[0]) <= 1e-9
        np.testing.assert_allclose(line.evaluate(s[0]), [x1[i], 0.0], rtol=0, atol=1e-9)
        D = p.candidates_distance_vector[i][tied]
        np.testing.assert_allclose(np.sort(D[:, 1]), [-np.pi, np.pi], rtol=0, atol=1e-12)
        np.testing.assert_allclose(D[:, 0], 0.0, atol=1e-9)
    # Every candidate is a point of the replicated curve at its distance (eqs. 58, 63):
    # x - D = r(s) + k T for whole k, and |D| is the candidate's distance.
    pts = X[:, None, :] - p.candidates_distance_vector
    k = (pts - line.evaluate(p.candidates_s)) / TWO_PI
    np.testing.assert_allclose(k, np.round(k), rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(p.candidates_distance_vector, axis=-1), p.candidates_distance,
                               rtol=0, atol=1e-12)


@pytest.mark.parametrize("make", LINES.values(), ids=LINES.keys())
def test_line_tie_tolerance_is_that_of_other_ties(make):
    """At x_2 = pi + d the replicas are at pi -+ d: a tie while 2 d <= tie_tolerance * size."""
    line = make()
    size = float(np.ptp(line._coarse(0.0)[1][:, 0]))  # the curve's size: its extent in x_1
    tol = 1e-8
    for d, tied in ((0.0, True), (0.2 * tol * size, True), (0.45 * tol * size, True),
                    (0.55 * tol * size, False), (1e-6, False), (0.3, False)):
        for sign in (1.0, -1.0):
            x = [2.0, np.pi + sign * d]
            p = closest_point(line, x, tie_tolerance=tol)
            assert bool(p.ambiguous) is tied, (d, sign)
            np.testing.assert_allclose(p.distance, np.pi - d, rtol=0, atol=1e-12)
    # tie_tolerance = 0 still flags the exact tie (equal distances)
    assert closest_point(line, [2.0, np.pi], tie_tolerance=0.0).ambiguous


# ----------------------------------------------------------------------------------------
# The field: prev chooses the replica (Sec. III, item 3)
# ----------------------------------------------------------------------------------------

@pytest.mark.parametrize("make", LINES.values(), ids=LINES.keys())
def test_line_tie_prev_chooses_the_replica(make):
    """Off the line the field is v_r (H, -G) below x_2 = pi (towards x_2 = 0) and
    v_r (H, G) above it (towards x_2 = 2 pi), G = G(D), H = sqrt(1 - G^2) (eqs. 19-20,
    24; T* = (1, 0)). On the line both are possible; prev picks the nearer in direction."""
    kf, v_r = 1.0, 1.5
    field = VectorField(make(), v_r, ArctanGain(kf))
    G = arctan_G(np.pi, kf)
    H = np.sqrt(1.0 - G * G)
    down, up = v_r * np.array([H, -G]), v_r * np.array([H, G])
    x = np.array([2.0, np.pi])
    for prev, expected in ((up, up), (down, down), ([0.0, 1.0], up), ([0.2, -1.0], down)):
        e = field.evaluate(x, prev=prev)
        assert e.ambiguous
        np.testing.assert_allclose(e.psi, expected, rtol=0, atol=1e-12)
        np.testing.assert_allclose(e.distance, np.pi, rtol=0, atol=1e-12)
        # the chosen replica's closest point and D
        below = expected[1] < 0
        np.testing.assert_allclose(e.closest_point, [2.0, 0.0 if below else TWO_PI], rtol=0, atol=1e-9)
        np.testing.assert_allclose(e.distance_vector, [0.0, np.pi if below else -np.pi], rtol=0, atol=1e-9)
    # a batch of prevs, broadcast against a batch of the point
    P = np.array([up, down, down, up])
    e = field.evaluate(np.tile(x, (4, 1)), prev=P)
    np.testing.assert_allclose(e.psi, P, rtol=0, atol=1e-12)
    # Without prev, one of the two; the one-point call and the batch agree.
    psi = field(x)
    assert min(np.abs(psi - up).max(), np.abs(psi - down).max()) <= 1e-12
    np.testing.assert_allclose(field(x[None])[0], psi, rtol=0, atol=1e-15)
    # the limits from either side are those two vectors (G and H change by O(eps))
    np.testing.assert_allclose(field(x - [0.0, 1e-9]), down, rtol=0, atol=1e-8)
    np.testing.assert_allclose(field(x + [0.0, 1e-9]), up, rtol=0, atol=1e-8)


@pytest.mark.parametrize("make", LINES.values(), ids=LINES.keys())
@pytest.mark.parametrize("side", [-1.0, 1.0], ids=["from-below", "from-above"])
def test_guidance_keeps_the_side_it_comes_from(make, side):
    """A robot reaching x_2 = pi from one side keeps that side's command (Sec. III, item 3)."""
    kf, v_r = 2.0, 1.0
    guide = Guidance(VectorField(make(), v_r, ArctanGain(kf)))
    guide.command([2.0, np.pi + side * 1e-3], t=0.0)
    v = guide.command([2.0, np.pi], t=0.01)
    G = arctan_G(np.pi, kf)
    np.testing.assert_allclose(v, v_r * np.array([np.sqrt(1.0 - G * G), side * G]), rtol=0, atol=1e-12)
    assert guide.last.ambiguous


def test_python_one_point_declines_near_half_a_period():
    """The one-point call of a user's curve hands a point with a coordinate of D near half
    a period to the general path (which holds both replicas' candidates)."""
    field = VectorField(_line_parametric(), 1.0, ArctanGain(1.0))
    one = python_one_point(field, 0.0)
    assert one is not None
    for x2 in (np.pi, np.pi - 1e-9, np.pi + 1e-3, -np.pi):
        assert one(np.array([2.0, x2]), 0.0) is None, x2
    # away from it, the one-point call answers, with the batch's value
    x = np.array([2.0, 1.0])
    psi = one(x, 0.0)
    assert psi is not None
    np.testing.assert_allclose(psi, field(x[None])[0], rtol=0, atol=1e-12)


# ----------------------------------------------------------------------------------------
# The singular set and Prop. 4
# ----------------------------------------------------------------------------------------

@pytest.mark.parametrize("make", LINES.values(), ids=LINES.keys())
def test_line_singular_set_is_the_line_at_half_a_period(make):
    """The points of the torus equidistant from two replicas of r = (s, 0): x_2 = pi (mod 2 pi)."""
    line = make()
    x1 = np.linspace(-1.0, 7.0, 9)
    x2 = np.pi + np.array([-3 * TWO_PI, -1.0, -0.5, -0.1, 0.0, 0.1, 0.5, 1.0, TWO_PI])
    grid = np.stack(np.meshgrid(x1, x2, indexing="ij"), -1)
    on = np.isclose(np.mod(x2 - np.pi + 1.0, TWO_PI), 1.0, rtol=0, atol=1e-12)  # x_2 = pi mod 2 pi
    expected = np.broadcast_to(on[None, :], grid.shape[:-1])
    np.testing.assert_array_equal(singular_points(line, grid, tolerance=0.05), expected)


@pytest.mark.parametrize("make", LINES.values(), ids=LINES.keys())
def test_line_singular_constant_is_zero(make):
    """K(x_P) of eq. (49): the closest points y = (x_1, 0), z = (x_1, 2 pi) have
    (z - y) . T* = 0, so K = 0, and x_P is unapproachable for every G > 0 (eq. 52)."""
    line = make()
    x_P = np.array([2.0, np.pi])
    assert singular_constant(line, x_P) == 0.0
    a = approachability(VectorField(line, 1.0, ArctanGain(0.3)), x_P)
    assert a.K == 0.0 and a.threshold == 0.0 and a.unapproachable
    np.testing.assert_allclose(a.G, arctan_G(np.pi, 0.3), rtol=1e-14)


# ----------------------------------------------------------------------------------------
# The joint-space curve of Sec. VI-E
# ----------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def joint_curve():
    from curvefield.sim.manipulator import CircleTask, plan_joint_path

    path = plan_joint_path(CircleTask(), points_per_lap=24)
    assert path.success, path.message
    return path.curve


def _branch_distances(curve, X, j, m=100_000):
    """Brute force: the distances to the curve's replicas with ``x_j - r_j`` in ``[0, T)``
    and in ``[-T, 0)`` (the other coordinates on their nearest replica), by ``m`` samples."""
    R = curve.evaluate(np.arange(m) / m)
    d = X[:, None, :] - R[None]
    d -= TWO_PI * np.round(d / TWO_PI)
    a = d.copy()
    a[..., j] = np.mod(d[..., j], TWO_PI)
    b = a.copy()
    b[..., j] -= TWO_PI
    return np.linalg.norm(a, axis=-1).min(axis=1), np.linalg.norm(b, axis=-1).min(axis=1)


def test_joint_curve_half_period_tie(joint_curve):
    """Where joint 3's speed along the path vanishes (s*), x_P = r(s*) + pi e_3 has two
    closest points at distance pi: r(s*) on two replicas (D = +-pi e_3)."""
    c, j = joint_curve, 2
    s_star = brentq(lambda s: c.derivative(s)[j], 0.3, 0.42)
    x_P = c.evaluate(s_star) + np.pi * np.eye(6)[j]
    dA, dB = _branch_distances(c, x_P[None], j)
    assert abs(dA[0] - np.pi) <= 1e-9 and abs(dB[0] - np.pi) <= 1e-9  # both replicas: pi, and no nearer point
    p = closest_point(c, x_P)
    assert p.ambiguous and not p.continuum
    np.testing.assert_allclose(p.distance, np.pi, rtol=0, atol=1e-12)
    tied = p.tied
    D = p.candidates_distance_vector[tied]
    np.testing.assert_allclose(p.candidates_s[tied], s_star, rtol=0, atol=1e-8)
    assert tied.sum() == 2
    np.testing.assert_allclose(np.sort(D[:, j]), [-np.pi, np.pi], rtol=0, atol=1e-9)


@pytest.mark.parametrize("offset", [0.0, 0.05, 0.2])
def test_joint_curve_singular_set_matches_brute_force(joint_curve, offset):
    """Across the replicas' tie surface near x_P, off it along a normal direction (the two
    closest points then differ in s, by less than a sample): a point is flagged exactly
    where the brute-force distances to the two replicas are within the tolerance."""
    c, j = joint_curve, 2
    s_star = brentq(lambda s: c.derivative(s)[j], 0.3, 0.42)
    T = c.derivative(s_star)
    T /= np.linalg.norm(T)
    w = np.random.default_rng(3).normal(size=6)
    w[j] = 0.0
    w -= (w @ T) * T
    w /= np.linalg.norm(w)
    u = np.linspace(-0.02, 0.02, 41)
    X = c.evaluate(s_star) + np.pi * np.eye(6)[j] + offset * w + u[:, None] * np.eye(6)[j]
    dA, dB = _branch_distances(c, X, j)
    tol = 2e-3
    gap = np.abs(dA - dB)
    sure = np.abs(gap - tol) > 1e-6  # the brute force's sampling error is ~1e-9
    flags = singular_points(c, X, tolerance=tol)
    assert flags.any()
    np.testing.assert_array_equal(flags[sure], (gap <= tol)[sure])
    # the distance is the nearer replica's
    np.testing.assert_allclose(closest_point(c, X).distance, np.minimum(dA, dB), rtol=0, atol=1e-8)


# ----------------------------------------------------------------------------------------
# Tolerances scale with the curve's size on the torus too
# ----------------------------------------------------------------------------------------

def _small_loop(centre, wrapped):
    """A circle of radius 0.01 on the 2-torus, its coordinates wrapped into [0, 2 pi) or not."""
    def r(s, t):
        p = np.asarray(centre) + 0.01 * np.stack([np.cos(s), np.sin(s)], -1)
        return np.mod(p, TWO_PI) if wrapped else p
    return ParametricCurve(r, (0.0, TWO_PI), periods=(TWO_PI, TWO_PI))


def test_a_loop_across_the_seam_has_its_own_size():
    """Given in wrapped coordinates across the seam x = 0, the loop's samples span [0, 2 pi):
    its size is still 0.02 (the samples joined through the nearest replicas), so the tie
    tolerance (1e-8 of the size) is that of the same loop away from the seam."""
    from curvefield.projection import _coarse_geometry

    seam, inside = _small_loop((0.0, 0.0), True), _small_loop((np.pi, np.pi), False)
    for c in (seam, inside):
        assert abs(_coarse_geometry(c, 0.0)[3] - 0.02) <= 1e-6
    # 2e-8 from the centre the distances to the loop differ by 4e-8 >> 1e-8 * 0.02: one
    # closest point; exactly at the centre, a continuum.
    for c, centre in ((seam, (0.0, 0.0)), (inside, (np.pi, np.pi))):
        off = closest_point(c, np.asarray(centre) + [2e-8, 0.0])
        at = closest_point(c, np.asarray(centre))
        assert not off.ambiguous and at.ambiguous and at.continuum
        np.testing.assert_allclose(off.distance, 0.01 - 2e-8, rtol=0, atol=1e-15)
