"""The field at the two ends of an open (bounded) curve, which the paper does not have.

Two families of cases, each against an independent computation:

- A segment sliding along itself, ``r(s, t) = (s + U t, 0)`` for ``s`` in ``[0, 1]``:
  its distance function is the closed form ``D(x, t) = |x - clip(x_1 - U t, 0, 1) e_1 -
  U t e_1|``, so ``dD/dt`` along the field is a central difference of that formula, and
  Prop. 2's inequality ``dD/dt <= -eta G(D)`` is checked where ``s*`` is an endpoint
  (the endpoint's whole velocity ``U e_1`` must be fed forward there).
- The static unit segment: the field across the final end's normal plane (continuity,
  a Lipschitz bound, the jacobian against central differences on both sides and across
  it), the closed form of the fade, and robots that must come to rest at the end.

Tolerances: the closest point is refined to ``|delta s| <= 1e-12 (s1 - s0)``, so the
field carries ~1e-11 errors in units of ``v_r`` for these O(1) curves.
"""

from __future__ import annotations

import numpy as np
import pytest

from curvefield import (
    ArctanGain,
    AssumptionError,
    DegenerateCurveError,
    Guidance,
    ParametricCurve,
    VectorField,
    _compiled,
)
from curvefield._one_point import PythonOnePoint
from curvefield.analysis import local_speed
from curvefield.curves import from_formulas, segment
from curvefield.sim import simulate_integrator

U = 0.7  # the sliding segment's speed along itself (the issue's example)


def _sliding(s, t):
    return np.stack([s + U * t, 0.0 * s], axis=-1)


SLIDING = ParametricCurve(_sliding, (0.0, 1.0), closed=False,
                          dr_ds=lambda s, t: np.stack([1.0 + 0.0 * s, 0.0 * s], axis=-1),
                          dr_dt=lambda s, t: np.stack([U + 0.0 * s, 0.0 * s], axis=-1))
UNIT = segment([0.0, 0.0], [1.0, 0.0])
ZONE = 0.05  # the documented default zone of each end: 5 % of s1 - s0 (= in x for both segments)


def sliding_distance(x, t):
    """The distance from ``x (..., 2)`` to the sliding segment at ``t``, in closed form."""
    foot = np.clip(x[..., 0] - U * t, 0.0, 1.0) + U * t
    return np.hypot(x[..., 0] - foot, x[..., 1])


def profile(u):
    """The fade profile phi(u) = u (2 - u) on [0, 1], 1 beyond."""
    u = np.clip(u, 0.0, 1.0)
    return u * (2.0 - u)


def arctan_G(D, kf):
    return (2.0 / np.pi) * np.arctan(kf * D)


def norm(v):
    return np.linalg.norm(v, axis=-1)


# ----------------------------------------------------------------------------------------
# Item: moving bounded open curves (the endpoint's whole velocity where s* is pinned)
# ----------------------------------------------------------------------------------------

def test_local_speed_counts_the_endpoints_whole_velocity():
    # The segment's normal velocity is zero everywhere; its ends move at U along it, and
    # s* cannot follow them there: v_m = U.
    assert local_speed(SLIDING, [0.0, 1.0, 2.5]) == pytest.approx(U, rel=0, abs=1e-12)
    assert local_speed(SLIDING, [0.0], samples=7, end_fade=0.2) == pytest.approx(U, rel=0, abs=1e-12)


T_MOVE = 0.5
START, END = U * T_MOVE, 1.0 + U * T_MOVE  # the segment's ends at T_MOVE
BEHIND = np.array([[START - 1.0, 0.5], [START - 0.3, -0.2], [START - 2.0, 0.0], [START - 1e-3, 0.4]])
PAST = np.array([[END + 1.0, 0.5], [END + 0.2, -0.3], [END + 1e-3, 0.2], [END + 3.0, 0.0]])
INSIDE = np.array([[START + 0.5, 0.4], [START + 0.02, -0.3], [END - 0.01, 0.25], [START + 0.97, -1.0]])


def test_feedforward_is_the_endpoints_velocity_where_s_star_is_pinned():
    f = VectorField(SLIDING, 1.0, ArctanGain(1.0))
    for X in (BEHIND, PAST):
        e = f.evaluate(X, T_MOVE)
        np.testing.assert_allclose(e.feedforward, np.broadcast_to([U, 0.0], X.shape), rtol=0, atol=1e-15)
    # Away from the ends the paper's Pi_T dr/dt: zero for a segment sliding along itself.
    e = f.evaluate(np.array([[START + 0.5, 0.4], [START + 0.3, -2.0]]), T_MOVE)
    np.testing.assert_allclose(e.feedforward, 0.0, rtol=0, atol=1e-15)


def _dD_dt_along(field, X, t, h=1e-6):
    """dD/dt along x' = Psi, a central difference of the closed-form distance."""
    psi = field(X, t)
    return (sliding_distance(X + h * psi, t + h) - sliding_distance(X - h * psi, t - h)) / (2.0 * h)


@pytest.mark.parametrize("reverse", [False, True])
def test_prop2_inequality_where_the_closest_point_is_an_endpoint(reverse):
    f = VectorField(SLIDING, 1.0, ArctanGain(1.3), reverse=reverse)
    X = np.concatenate([BEHIND, PAST, INSIDE])
    e = f.evaluate(X, T_MOVE)
    rate = _dD_dt_along(f, X, T_MOVE)
    bound = -e.eta * arctan_G(sliding_distance(X, T_MOVE), 1.3)
    # dD/dt <= -eta G(D) everywhere (central difference: ~1e-9 of error) ...
    assert np.all(rate <= bound + 1e-8), (rate - bound).max()
    # ... with equality inside (Prop. 2) and past the final end (no traversal there) ...
    k = len(BEHIND)
    equal = np.ones(X.shape[0], dtype=bool)
    equal[(k if reverse else 0):(2 * k if reverse else k)] = False  # behind the first end
    np.testing.assert_allclose(rate[equal], bound[equal], rtol=0, atol=1e-8)
    # ... and behind the first end dD/dt = -eta G(D) + eta H(D) T . D/D, below the bound
    # off the end's tangent line: the traversal term points at the curve there.
    first = np.array([END, 0.0]) if reverse else np.array([START, 0.0])
    Dvec = X[~equal] - first
    D = norm(Dvec)
    T = np.array([-1.0, 0.0]) if reverse else np.array([1.0, 0.0])
    H = np.sqrt(1.0 - arctan_G(D, 1.3) ** 2)
    np.testing.assert_allclose(rate[~equal], bound[~equal] + e.eta[~equal] * H * (Dvec @ T) / D, rtol=0, atol=1e-8)
    off = np.abs(X[~equal, 1]) > 0.0
    assert np.all((Dvec @ T)[off] < 0.0)
    # Lemma 6 still bounds eta, v_r - v_m <= eta <= v_r + v_m with v_m = U, but behind the
    # first end, where |Psi_S| > 1 and eta >= (v_r - v_m) / |Psi_S| (>= (v_r - v_m) / sqrt 2).
    size = norm(e.convergence + e.traversal)
    assert np.all(size[~equal] > 1.0) and np.all(size[equal] <= 1.0 + 1e-12)
    low = np.where(equal, 1.0 - U, (1.0 - U) / size)
    assert np.all((e.eta >= low - 1e-12) & (e.eta <= 1.0 + U + 1e-12))
    if not reverse:  # there the end moves away from the robot, and the weaker bound is needed
        assert np.any(e.eta[~equal] < 1.0 - U)


def test_an_endpoint_faster_than_the_robot_raises_or_saturates():
    slow = VectorField(SLIDING, 0.6, ArctanGain(1.0))
    with pytest.raises(AssumptionError, match="Assumption 3"):
        slow.evaluate(BEHIND[:1], T_MOVE)
    with pytest.raises(AssumptionError, match="Assumption 3"):
        slow(PAST[0], T_MOVE)
    # Away from the ends nothing moves normal to the segment: the paper's field.
    assert norm(slow(INSIDE[0], T_MOVE)) == pytest.approx(0.6, rel=1e-12)
    sat = VectorField(SLIDING, 0.6, ArctanGain(1.0), on_fast_curve="saturate")
    e = sat.evaluate(BEHIND, T_MOVE)
    assert e.saturated.all()
    np.testing.assert_allclose(e.psi, np.broadcast_to([0.6, 0.0], BEHIND.shape), rtol=0, atol=1e-15)


def test_the_issues_run_is_infeasible_not_a_success():
    res = simulate_integrator(VectorField(SLIDING, 0.6, ArctanGain(1.0)), [-1.0, 0.5], 10.0)
    assert res.status == "infeasible" and "Assumption 3" in res.message
    assert res.v_m == pytest.approx(U, abs=1e-12)


def test_a_fast_enough_robot_catches_the_sliding_segment():
    from scipy.integrate import solve_ivp

    kf = 2.0
    res = simulate_integrator(VectorField(SLIDING, 1.0, ArctanGain(kf)), [-1.0, 0.5], 5.0, dt=0.02)
    assert res.status in ("success", "end reached"), res.message
    # Prop. 2: D never grows (dD/dt <= -eta G(D) < 0 off the curve), and by the comparison
    # lemma it stays below z' = -beta G(z), z(0) = D(0), with beta = (v_r - v_m) / sqrt 2
    # (eta's lower bound behind the first end, where |Psi_S| <= sqrt 2).
    assert np.all(np.diff(res.distance) <= 1e-12)
    beta = (1.0 - U) / np.sqrt(2.0)
    z = solve_ivp(lambda t, z: -beta * arctan_G(z, kf), (0.0, 5.0), [res.distance[0]], t_eval=res.t,
                  rtol=1e-10, atol=1e-12).y[0]
    assert np.all(res.distance <= z + 1e-6)
    assert res.distance[-1] < 0.05 * res.distance[0]


@pytest.mark.parametrize("reverse", [False, True])
def test_moving_field_is_continuous_across_both_end_planes(reverse):
    f = VectorField(SLIDING, 1.0, ArctanGain(1.0), reverse=reverse)
    for plane in (START, END):
        for y in (0.3, -0.8):
            eps = 1e-9
            a, b = f(np.array([plane - eps, y]), T_MOVE), f(np.array([plane + eps, y]), T_MOVE)
            assert norm(a - b) <= 1e-6, (plane, y, a, b)


def test_moving_jacobian_matches_central_differences_near_the_ends():
    # dPsi/dt is itself a central difference of step time_step: a fine one here (its
    # truncation ~time_step^2 |d3 Psi/dt3| / 6 is ~1e-5 in the zones with the default 1e-4).
    f = VectorField(SLIDING, 1.0, ArctanGain(1.0), time_step=1e-6)
    X = np.array([[START - 0.3, 0.4], [START + 0.01, 0.3], [START + 0.04, -0.5], [END - 0.02, 0.2],
                  [END - 0.045, -0.6], [END + 0.2, 0.3], [START + 0.5, 0.7]])
    J, dt = f.jacobian(X, T_MOVE)
    h = 1e-5
    fd = np.stack([(f(X + h * e, T_MOVE) - f(X - h * e, T_MOVE)) / (2 * h) for e in np.eye(2)], axis=-1)
    np.testing.assert_allclose(J, fd, rtol=0, atol=1e-6)
    fd_t = (f(X, T_MOVE + h) - f(X, T_MOVE - h)) / (2 * h)
    np.testing.assert_allclose(dt, fd_t, rtol=0, atol=1e-6)


# ----------------------------------------------------------------------------------------
# Item: the end of an open path (the static unit segment)
# ----------------------------------------------------------------------------------------

def test_field_is_continuous_across_the_end_plane():
    # The issue's numbers: Psi(1 - 1e-9, 0.2) was (0.992, -0.126) and Psi(1, 0.2) = (0, -1).
    f = VectorField(UNIT, 1.0, ArctanGain(1.0))
    before, on, after = f(np.array([1.0 - 1e-9, 0.2])), f(np.array([1.0, 0.2])), f(np.array([1.0 + 1e-9, 0.2]))
    assert norm(before - on) <= 1e-6 and norm(after - on) <= 1e-6
    # On the plane the traversal is gone: Psi = -eta G(D) D/D with eta = v_r (static).
    np.testing.assert_allclose(on, [0.0, -arctan_G(0.2, 1.0)], rtol=0, atol=1e-12)


@pytest.mark.parametrize("reverse", [False, True])
def test_field_is_lipschitz_across_the_final_end_plane(reverse):
    f = VectorField(UNIT, 1.3, ArctanGain(1.5), reverse=reverse)
    plane = 0.0 if reverse else 1.0
    g = np.random.default_rng(3)
    y = g.uniform(-2.0, 2.0, 40)
    gap = 10.0 ** g.uniform(-8, -3, 40)
    inner = np.stack([plane + (gap if reverse else -gap) * g.uniform(0.1, 1.0, 40), y], axis=-1)
    outer = np.stack([plane - (gap if reverse else -gap) * g.uniform(0.1, 1.0, 40), y], axis=-1)
    ratio = norm(f(outer) - f(inner)) / norm(outer - inner)
    # A bound on |dPsi/dx| here: v_r (3 max|G'| + 2/ZONE) = 1.3 (4.5 + 40); a jump gives ~1/gap.
    assert ratio.max() <= 1.3 * (3 * 1.5 * 2 / np.pi + 2.0 / ZONE)


def _fd(f, X, h, t=0.0):
    return np.stack([(f(X + h * e, t) - f(X - h * e, t)) / (2 * h) for e in np.eye(X.shape[-1])], axis=-1)


def test_jacobian_matches_central_differences_on_both_sides_of_and_across_the_end_plane():
    f = VectorField(UNIT, 1.0, ArctanGain(1.2))
    y = np.array([0.3, -0.7, 1.5, 0.05])
    h = 1e-6
    for side in (-1.0, 1.0):  # 1e-3 from the plane: the differences stay on one side
        X = np.stack([1.0 + side * 1e-3 + 0 * y, y], axis=-1)
        np.testing.assert_allclose(f.jacobian(X)[0], _fd(f, X, h), rtol=0, atol=1e-6)
    # On the plane the field has a kink: the difference across it is the mean of the
    # one-sided derivatives in x, to h/4 times the jump of the second derivative (~2 v_r /
    # ZONE^2 = 800 from the fade: 2e-6), and smooth in y.
    P = np.stack([1.0 + 0 * y, y], axis=-1)
    J_in = f.jacobian(P - [1e-9, 0.0])[0]
    J_out = f.jacobian(P + [1e-9, 0.0])[0]
    h = 1e-8
    fd = _fd(f, P, h)
    np.testing.assert_allclose(fd[..., 0], 0.5 * (J_in + J_out)[..., 0], rtol=0, atol=1e-5)
    np.testing.assert_allclose(fd[..., 1], J_in[..., 1], rtol=0, atol=1e-5)
    np.testing.assert_allclose(fd[..., 1], J_out[..., 1], rtol=0, atol=1e-5)
    assert np.all(np.isfinite(f.jacobian(P)[0])) and np.abs(f.jacobian(P)[0]).max() < 100.0


def test_fade_closed_form_on_a_static_segment():
    v_r, kf = 1.3, 0.8
    f = VectorField(segment([0.0, 0.0], [10.0, 0.0]), v_r, ArctanGain(kf))
    x = np.array([9.0, 9.5, 9.6, 9.9, 9.999, 10.0])
    on = f(np.stack([x, 0 * x], axis=-1))
    # On the curve, within the last 5 % (0.5 m): v_r phi((10 - x) / 0.5) along the segment.
    w = profile((10.0 - x) / 0.5)
    np.testing.assert_allclose(on, np.stack([v_r * w, 0 * x], axis=-1), rtol=0, atol=1e-11)
    # Off the curve in the zone: -eta G(D) D/D + eta w H(D) T with eta = v_r (a = 1).
    off = f(np.array([[9.75, 0.4]]))[0]
    G = arctan_G(0.4, kf)
    np.testing.assert_allclose(off, v_r * np.array([profile(0.5) * np.sqrt(1 - G**2), -G]), rtol=0, atol=1e-11)
    # A settable length: end_fade = 2 (|dr/ds| = 10: 0.2 in s) halves the speed's fade.
    g = VectorField(f.curve, v_r, ArctanGain(kf), end_fade=2.0)
    np.testing.assert_allclose(g(np.array([9.0, 0.0])), [v_r * profile(0.5), 0.0], rtol=0, atol=1e-11)
    np.testing.assert_allclose(g(np.array([7.0, 0.0])), [v_r, 0.0], rtol=0, atol=1e-11)


@pytest.mark.parametrize("bad, exc", [(0.0, ValueError), (-1.0, ValueError), (np.nan, ValueError),
                                      (np.inf, ValueError), ("0.5", TypeError)])
def test_bad_end_fade_names_it(bad, exc):
    with pytest.raises(exc, match="end_fade"):
        VectorField(UNIT, 1.0, ArctanGain(1.0), end_fade=bad)


def test_end_fade_needs_a_tangent_at_the_ends():
    cusp = ParametricCurve(lambda s, t: np.stack([s**3, s**2], axis=-1), (0.0, 1.0), closed=False,
                           dr_ds=lambda s, t: np.stack([3 * s**2, 2 * s], axis=-1))
    with pytest.raises(DegenerateCurveError, match="end_fade"):
        VectorField(cusp, 1.0, ArctanGain(1.0), end_fade=0.1)(np.array([0.5, 0.6]))


def _settles_at(res, end, zone_start, direction, tol):
    """The run ends at rest at ``end``, slowing down without a sign flip of its speed;
    ``tol`` is the integration's error (an adaptive solver's ``atol`` lets it cross the
    plane by that much, and the field then points back)."""
    assert res.status == "end reached", res.message
    assert norm(res.x[-1] - end) <= 1e-3
    speed = norm(res.command)
    assert speed[-1] <= 1e-3
    along = res.command @ direction
    assert np.all(along >= -tol)  # never back across the end's plane
    assert np.all((res.x - end) @ direction <= tol)  # never past it
    inside = np.flatnonzero((res.x - zone_start) @ direction >= 0.0)
    assert inside.size > 10
    assert np.all(np.diff(speed[inside[0]:]) <= tol)  # the speed falls monotonically


@pytest.mark.parametrize("method", ["rk4", "RK45"])
@pytest.mark.parametrize("reverse", [False, True])
def test_a_robot_comes_to_rest_at_the_end(method, reverse):
    f = VectorField(UNIT, 1.0, ArctanGain(4.0), reverse=reverse)
    x0 = [0.9, -0.3] if reverse else [0.1, 0.3]
    # (scipy's default rtol = 1e-6 would let the solver cross the plane by ~1e-6 |x|)
    tight = {} if method == "rk4" else dict(rtol=1e-8, atol=1e-10)
    res = simulate_integrator(f, x0, 4.0, dt=0.01, method=method, **tight)
    end, zone_start, direction = ((np.array([0.0, 0.0]), np.array([ZONE, 0.0]), np.array([-1.0, 0.0])) if reverse
                                  else (np.array([1.0, 0.0]), np.array([1.0 - ZONE, 0.0]), np.array([1.0, 0.0])))
    _settles_at(res, end, zone_start, direction, 1e-12 if method == "rk4" else 1e-8)


def test_guidance_loop_comes_to_rest_at_the_end():
    guide = Guidance(VectorField(UNIT, 1.0, ArctanGain(4.0)))
    x = np.array([0.1, 0.3])
    speeds = []
    for k in range(600):  # a 100 Hz loop on a point robot for 6 s
        v = guide.command(x, t=0.01 * k)
        speeds.append(norm(v))
        assert x[0] <= 1.0
        x = x + 0.01 * v
    assert norm(x - [1.0, 0.0]) <= 1e-3 and speeds[-1] <= 1e-3


# ----------------------------------------------------------------------------------------
# Every path: the one-point calls and the compiled kernels give the batch's numpy values
# ----------------------------------------------------------------------------------------

NEAR_ENDS = np.array([[-0.5, 0.3], [0.01, 0.2], [0.03, -0.4], [0.5, 0.3], [0.97, 0.1], [0.999, -0.2],
                      [1.0, 0.0], [1.4, 0.3], [0.96, 0.0], [0.02, 0.0]])


def test_python_one_point_call_computes_the_fade():
    for f, t in ((VectorField(SLIDING, 1.0, ArctanGain(1.0)), 0.0),
                 (VectorField(SLIDING, 1.0, ArctanGain(1.0), end_fade=0.1, reverse=True), 0.0),
                 (VectorField(UNIT, 1.0, ArctanGain(1.0), end_fade=0.03), 0.0)):
        one = PythonOnePoint(f)
        reference = f.evaluate(NEAR_ENDS, t).psi
        for x, ref in zip(NEAR_ENDS, reference):
            got = one(x, t)
            zone_interior = 0.0 < x[0] < 1.0 and (x[0] < 0.05 or x[0] > 0.95) and x[1] != 0.0
            if zone_interior and f.curve is SLIDING:
                assert got is not None, x  # computed here, not handed to the general path
            if got is not None:
                np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12)
            np.testing.assert_allclose(f(x, t), ref, rtol=0, atol=1e-12)


FORMULA_SLIDING = from_formulas(["s + 0.7*t", "0.2*sin(2*s)"], closed=False, s_range=(0.0, 1.0))


@pytest.mark.parametrize("kw", [{}, dict(reverse=True), dict(end_fade=0.2), dict(normalized=False),
                                dict(end_fade=0.1, reverse=True)])
def test_compiled_kernels_agree_with_numpy_near_the_ends(kw):
    if not _compiled.available():
        pytest.skip("numba unavailable or switched off: the numpy path is the only one")
    for curve, t in ((FORMULA_SLIDING, 0.4), (UNIT, 0.0)):
        f = VectorField(curve, 1.5, ArctanGain(1.1), **kw)
        X = NEAR_ENDS + [0.7 * t, 0.0]
        got = _compiled.evaluate(f, X, t)
        assert got is not None
        ref = f._sample_numpy(X, t, None, numpy_only=True)
        for k in ("psi", "convergence", "traversal", "feedforward", "eta", "distance", "tangent"):
            np.testing.assert_allclose(got[k], ref[k], rtol=0, atol=1e-12, err_msg=k)
        for k in ("at_end", "saturated"):
            np.testing.assert_array_equal(got[k], ref[k], err_msg=k)
        for x, r in zip(X, ref["psi"]):
            np.testing.assert_allclose(f(x, t), r, rtol=0, atol=1e-12)
