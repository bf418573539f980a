"""The quadrotor of Sec. VI-D: the model of eq. (56), the controller, and flights.

Expected values come from the theory or from independent computations (closed forms,
``scipy.integrate.solve_ivp``, ``scipy.linalg.expm``, ``scipy.spatial.transform``),
never from the library's own output. Each tolerance is justified where it is used.

Budget: the field costs a few ms per control step (three points, field and jacobian),
so the flights are kept to a few hundred steps each and shared through module fixtures.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm
from scipy.optimize import brentq
from scipy.spatial.transform import Rotation

from curvefield import ArctanGain, AssumptionError, ParametricCurve, VectorField, analysis
from curvefield.curves import circle, segment, trefoil
from curvefield.sim.quadrotor import (
    QuadrotorController,
    QuadrotorParams,
    QuadrotorResult,
    QuadrotorState,
    quadrotor_rollout,
    quadrotor_step,
    reference_attitude,
    simulate_quadrotor,
)
from curvefield.sim.result import SimulationResult

E1, E2, E3 = np.eye(3)


def skew(w):
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def rot_y(theta):
    return Rotation.from_euler("y", theta).as_matrix()


def zyx_attitude(z, yaw):
    """The rotation ``Rz(yaw) Ry(pitch) Rx(roll)`` whose third column is the unit ``z``.

    Independent of the library: ``Ry(th) Rx(ph) e3 = [sin th cos ph, -sin ph, cos th cos ph]``,
    so with ``z' = Rz(-yaw) z``: ``ph = -asin(z'_y)``, ``th = atan2(z'_x, z'_z)``.
    """
    zp = Rotation.from_euler("z", -yaw).as_matrix() @ z
    roll = -math.asin(zp[1])
    pitch = math.atan2(zp[0], zp[2])
    return Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix()


def eq56_rhs(t, y, thrust, w, m, g, c):
    """Eq. (56) with R as 9 numbers: p' = v, v' = R z tau/m - g z - c v/m, R' = R S(w)."""
    v, R = y[3:6], y[6:].reshape(3, 3)
    return np.concatenate([v, R[:, 2] * thrust / m - g * E3 - (c / m) * v, (R @ skew(w)).ravel()])


def ortho_error(R):
    return np.max(np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)), axis=(-2, -1))


# ----------------------------------------------------------------------------------------
# Parameters and validation
# ----------------------------------------------------------------------------------------

def test_params_defaults_follow_the_paper_and_the_weight():
    p = QuadrotorParams()
    assert p.m == 0.5  # Sec. VI-D
    assert p.max_thrust == pytest.approx(2 * 0.5 * 9.81, rel=1e-15)  # documented default: 2 m g
    assert 0.0 < p.min_thrust < p.hover_thrust
    assert np.allclose(p.drag_force([1.0, -2.0, 0.5]), -0.1 * np.array([1.0, -2.0, 0.5]))  # f_d = -c_d v


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(m=-1.0), "m"), (dict(m=0.0), "m"), (dict(g=0.0), "g"), (dict(drag=-0.1), "drag"),
        (dict(max_thrust=0.0), "max_thrust"), (dict(max_thrust=np.inf), "max_thrust"),
        (dict(min_thrust=-1.0), "min_thrust"), (dict(max_thrust=5.0, min_thrust=5.0), "min_thrust"),
        (dict(max_body_rate=0.0), "max_body_rate"),
    ],
)
def test_params_reject_bad_values_naming_the_argument(kwargs, name):
    with pytest.raises(ValueError, match=rf"\b{name}\b"):
        QuadrotorParams(**kwargs)


def test_params_reject_wrong_types():
    with pytest.raises(TypeError, match=r"\bm\b"):
        QuadrotorParams(m="heavy")


@pytest.mark.parametrize(
    "kwargs, name, exc",
    [
        (dict(k_v=0.0), "k_v", ValueError), (dict(k_w=-3.0), "k_w", ValueError),
        (dict(fd_step=0.0), "fd_step", ValueError), (dict(yaw=np.nan), "yaw", ValueError),
        (dict(feedforward="yes"), "feedforward", TypeError),
    ],
)
def test_controller_rejects_bad_values(kwargs, name, exc):
    with pytest.raises(exc, match=rf"\b{name}\b"):
        QuadrotorController(**kwargs)


def test_controller_unknown_yaw_mode_lists_the_valid_ones():
    with pytest.raises(ValueError, match=r"yaw_mode.*'constant'.*'velocity'"):
        QuadrotorController(yaw_mode="heading")


def test_state_rejects_a_matrix_that_is_not_a_rotation():
    with pytest.raises(ValueError, match="attitude"):
        QuadrotorState(np.zeros(3), np.zeros(3), 2.0 * np.eye(3))
    with pytest.raises(ValueError, match="attitude"):
        QuadrotorState(np.zeros(3), np.zeros(3), np.diag([1.0, 1.0, -1.0]))  # a reflection
    with pytest.raises(ValueError, match="position"):
        QuadrotorState(np.zeros(2), np.zeros(3), np.eye(3))


LINE_FIELD = VectorField(segment([-50.0, 0.0, 2.0], [50.0, 0.0, 2.0]), v_r=1.0, gain=ArctanGain(2.0))


@pytest.mark.parametrize(
    "kwargs, name, exc",
    [
        (dict(p0=[0.0, 0.0]), "p0", ValueError), (dict(p0=[0.0, np.nan, 1.0]), "p0", ValueError),
        (dict(duration=0.0), "duration", ValueError), (dict(dt=-0.025), "dt", ValueError),
        (dict(v0=[1.0, 0.0]), "v0", ValueError), (dict(R0=np.ones((3, 3))), "R0", ValueError),
        (dict(sigma_tau=-1.0), "sigma_tau", ValueError), (dict(sigma_omega=-0.5), "sigma_omega", ValueError),
        (dict(seed="seven"), "seed", TypeError), (dict(seed=-1), "seed", ValueError),
        (dict(max_steps=0), "max_steps", ValueError), (dict(params={"m": 0.5}), "params", TypeError),
        (dict(controller=None), "controller", TypeError),
    ],
)
def test_simulate_rejects_bad_inputs_naming_the_argument(kwargs, name, exc):
    args = dict(p0=[0.0, -1.0, 1.5], duration=1.0)
    args.update(kwargs)
    p0, duration = args.pop("p0"), args.pop("duration")
    with pytest.raises(exc, match=rf"\b{name}\b"):
        simulate_quadrotor(LINE_FIELD, p0, duration, **args)


def test_simulate_rejects_a_field_that_is_not_a_3d_vector_field():
    with pytest.raises(TypeError, match="field"):
        simulate_quadrotor(lambda x, t: x, [0.0, 0.0, 0.0], 1.0)
    planar = VectorField(circle(1.0), v_r=1.0, gain=ArctanGain(1.0))
    with pytest.raises(ValueError, match="field"):
        simulate_quadrotor(planar, [0.0, 0.0, 0.0], 1.0)


def test_command_rejects_a_bad_state():
    with pytest.raises(TypeError, match="state"):
        QuadrotorController().command(LINE_FIELD, np.zeros(3), 0.0)


# ----------------------------------------------------------------------------------------
# The model of eq. (56)
# ----------------------------------------------------------------------------------------

M, G_ACC, CD = 0.5, 9.81, 0.1
THRUST, RATE = 6.0, np.array([0.7, -1.1, 0.4])
R_START = expm(skew([-0.1, 0.2, 0.3]))
P_START, V_START = np.array([1.0, 2.0, 3.0]), np.array([0.5, -0.2, 0.1])


def _rollout_error(h, duration=1.0):
    n = int(round(duration / h))
    p, v, R = quadrotor_rollout((P_START, V_START, R_START), np.full(n, THRUST), np.tile(RATE, (n, 1)), h,
                                QuadrotorParams(m=M, g=G_ACC, drag=CD))
    y0 = np.concatenate([P_START, V_START, R_START.ravel()])
    # DOP853 at rtol = atol = 1e-13: its error is ~1e-12, far below the RK4 errors measured here.
    sol = solve_ivp(eq56_rhs, (0.0, duration), y0, args=(THRUST, RATE, M, G_ACC, CD), method="DOP853",
                    rtol=1e-13, atol=1e-13)
    y = sol.y[:, -1]
    err_pv = max(np.abs(p[-1] - y[:3]).max(), np.abs(v[-1] - y[3:6]).max())
    return err_pv, R[-1]


def test_step_matches_an_independent_integration_of_eq56():
    err, R_end = _rollout_error(0.025)  # the paper's step
    # A millionth of the 1 m / 1 m/s scale of the motion after 40 steps: a requirement,
    # met with margin by a 4th-order scheme (C h^4 with h^4 = 4e-7).
    assert err < 1e-6
    # The attitude is exact for a constant body rate: R(T) = R0 expm(S(w T)); 40 products
    # of rotations accumulate ~40 roundings of 1e-16.
    assert np.abs(R_end - R_START @ expm(skew(RATE * 1.0))).max() < 1e-13


def test_step_is_fourth_order():
    e1, _ = _rollout_error(0.05)
    e2, _ = _rollout_error(0.025)
    # Global error C h^4: halving h divides it by 16. The ratio's deviation from 16 is the
    # next term, O(h) relative: 20 % covers h = 0.05 with these O(1) rates.
    assert 16 * 0.8 < e1 / e2 < 16 * 1.2


def test_single_public_step_equals_solve_ivp():
    dt = 0.025
    s = quadrotor_step(QuadrotorState(P_START, V_START, R_START), THRUST, RATE, dt,
                       QuadrotorParams(m=M, g=G_ACC, drag=CD))
    y0 = np.concatenate([P_START, V_START, R_START.ravel()])
    sol = solve_ivp(eq56_rhs, (0.0, dt), y0, args=(THRUST, RATE, M, G_ACC, CD), method="DOP853",
                    rtol=1e-13, atol=1e-13)
    y = sol.y[:, -1]
    # RK4's local error is below about h^5 max|v| with |v| ~ |w|^4 tau/m ~ 50 here:
    # 1e-11 * 50 = 5e-10; 1e-8 leaves a factor 20 (the order itself is tested above).
    assert np.abs(s.position - y[:3]).max() < 1e-8
    assert np.abs(s.velocity - y[3:6]).max() < 1e-8
    assert np.abs(s.attitude - R_START @ expm(skew(RATE * dt))).max() < 1e-14  # exact up to rounding


def test_rotation_stays_orthonormal_over_1e5_steps():
    rng = np.random.default_rng(12)
    n = 100_000
    rates = rng.normal(0.0, 3.0, (n, 3))  # aggressive: 3 rad/s per axis, a new rate every step
    thrust = np.full(n, M * G_ACC)
    _, _, R = quadrotor_rollout((np.zeros(3), np.zeros(3), np.eye(3)), thrust, rates, 0.025, QuadrotorParams())
    # The exponential map keeps R on SO(3); only rounding accumulates (random walk of
    # ~1e-16 per product, sqrt(1e5) * 1e-16 ~ 3e-14): 1e-12 is the requirement.
    assert ortho_error(R).max() < 1e-12
    assert np.abs(np.linalg.det(R) - 1.0).max() < 1e-12
    # And it is the product of the step rotations (spot check against expm).
    Rk = np.eye(3)
    for k in range(50):
        Rk = Rk @ expm(skew(rates[k] * 0.025))
    assert np.abs(R[50] - Rk).max() < 1e-13


# ----------------------------------------------------------------------------------------
# Reference attitude (step 3)
# ----------------------------------------------------------------------------------------

def test_reference_attitude_has_z_along_a_r_and_the_requested_yaw():
    rng = np.random.default_rng(3)
    for _ in range(200):
        a = rng.normal(size=3) * [5.0, 5.0, 3.0] + [0.0, 0.0, 9.81]
        if a[2] <= 0.1:
            continue
        yaw = rng.uniform(-np.pi, np.pi)
        R = reference_attitude(a, yaw)
        assert np.abs(R.T @ R - np.eye(3)).max() < 1e-14  # a rotation, to rounding
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-14)
        assert np.allclose(R[:, 2], a / np.linalg.norm(a), rtol=0, atol=1e-15)
        # The ZYX yaw is the requested one, and R is the unique Rz(yaw) Ry Rx with that z axis.
        assert math.remainder(math.atan2(R[1, 0], R[0, 0]) - yaw, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
        assert np.abs(R - zyx_attitude(a / np.linalg.norm(a), yaw)).max() < 1e-12


def test_reference_attitude_rejects_zero_acceleration():
    with pytest.raises(ValueError, match="a_r"):
        reference_attitude([0.0, 0.0, 0.0], 0.0)


# ----------------------------------------------------------------------------------------
# The controller at chosen states
# ----------------------------------------------------------------------------------------

def test_cruise_on_a_line_needs_weight_plus_drag_and_no_rotation():
    """On the line at v = Psi = v_r e1: a_r = g z + c_d v/m, the field is constant along the
    line (J Psi = 0). Tilted forward so that R = R_r, the thrust is m |a_r| and the
    reference does not move (the predicted acceleration is 0), so omega = 0."""
    prm = QuadrotorParams()
    v_r = LINE_FIELD.v_r
    theta = math.atan2(prm.drag * v_r, prm.m * prm.g)  # pitch forward against the drag
    state = QuadrotorState([3.0, 0.0, 2.0], [v_r, 0.0, 0.0], rot_y(theta))
    tau, omega, diag = QuadrotorController().command(LINE_FIELD, state, 0.0, prm)
    expected = math.hypot(prm.m * prm.g, prm.drag * v_r)
    # Rounding only (the analytic jacobian on a line is exact): 1e-12 relative.
    assert tau == pytest.approx(expected, rel=1e-12)
    assert np.allclose(diag.reference_acceleration, [prm.drag * v_r / prm.m, 0.0, prm.g], atol=1e-12)
    # omega_d = log(R_r(+) R_r(-)^T)/(2h): roundings of 1e-16 divided by 2h = 0.02.
    assert np.abs(omega).max() < 1e-11
    assert diag.attitude_error < 1e-12


def test_at_rest_on_a_line_the_thrust_is_the_weight_and_the_drone_pitches_towards_psi():
    """At rest, level, on a horizontal line: a_r = k_v Psi + g z with Psi = v_r e1, so
    tau = m a_r . z = m g, R_r = Ry(atan(k_v v_r / g)), and since tau z_b/m = g z the
    predicted acceleration is 0 and omega_d = 0: omega = k_w sin(theta) e2."""
    prm = QuadrotorParams(max_body_rate=50.0)
    ctrl = QuadrotorController(k_v=4.0, k_w=8.0)
    tau, omega, diag = ctrl.command(LINE_FIELD, ([0.0, 0.0, 2.0], [0.0, 0.0, 0.0], np.eye(3)), 0.0, prm)
    theta = math.atan2(ctrl.k_v * LINE_FIELD.v_r, prm.g)
    assert tau == pytest.approx(prm.m * prm.g, rel=1e-14)
    assert np.allclose(diag.reference_attitude, rot_y(theta), atol=1e-14)
    assert np.allclose(omega, ctrl.k_w * math.sin(theta) * E2, atol=1e-12)
    assert diag.attitude_error == pytest.approx(theta, abs=1e-14)


def test_attitude_feedback_is_kw_sin_alpha_along_the_error_axis():
    """Step 5 against scipy's axis-angle: R = R_r exp(-alpha S(n)) so R^T R_r = exp(alpha S(n))."""
    prm = QuadrotorParams(max_body_rate=1e3)
    ctrl = QuadrotorController(k_w=3.0)
    x = ([1.0, -0.5, 2.3], [0.2, 0.4, -0.1])
    _, _, ref = ctrl.command(LINE_FIELD, (*x, np.eye(3)), 0.0, prm)  # R_r does not depend on R
    rng = np.random.default_rng(5)
    for alpha in (0.3, 1.2, 2.5):
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        R = ref.reference_attitude @ Rotation.from_rotvec(-alpha * n).as_matrix()
        tau, omega, diag = ctrl.command(LINE_FIELD, (*x, R), 0.0, prm)
        err = Rotation.from_matrix(R.T @ diag.reference_attitude).as_rotvec()
        assert np.allclose(err, alpha * n, atol=1e-12)
        assert diag.attitude_error == pytest.approx(alpha, abs=1e-12)
        assert np.allclose(diag.feedback_rate, ctrl.k_w * math.sin(alpha) * n, atol=1e-12)
        assert np.allclose(omega, diag.feedback_rate + diag.feedforward_rate, atol=1e-15)
        assert tau == pytest.approx(min(max(prm.m * diag.reference_acceleration @ R[:, 2], prm.min_thrust),
                                        prm.max_thrust), rel=1e-15)


def test_body_rate_is_clamped_in_norm_keeping_its_direction():
    prm = QuadrotorParams(max_body_rate=0.5)
    ctrl = QuadrotorController(k_w=100.0)
    R = Rotation.from_rotvec([0.4, -0.3, 0.2]).as_matrix()
    _, omega, diag = ctrl.command(LINE_FIELD, ([0.0, 0.5, 2.0], [0.0, 0.0, 0.0], R), 0.0, prm)
    raw = diag.feedback_rate + diag.feedforward_rate
    assert diag.rate_saturated
    assert np.linalg.norm(omega) == pytest.approx(0.5, rel=1e-14)
    assert np.allclose(omega / 0.5, raw / np.linalg.norm(raw), atol=1e-14)


RHO, V_R, H0 = 3.0, 1.0, 1.0
CIRCLE_FIELD = VectorField(circle(RHO, center=(0.0, 0.0, H0)), v_r=V_R, gain=ArctanGain(1.0))


def test_on_a_circle_the_reference_is_centripetal_and_turns_at_v_over_rho():
    """Exact steady flight on the circle (p on it, v = Psi = v_r T, R = R_r, velocity yaw):
    a_r = -(v_r^2/rho) r_hat + g z + c_d v/m; R_r(t) = Rz(v_r t/rho) R_r(0), a rigid turn
    about z, so the body rate is R^T (v_r/rho) z and the thrust m |a_r|."""
    prm = QuadrotorParams()
    ctrl = QuadrotorController(yaw_mode="velocity")
    p = np.array([RHO, 0.0, H0])
    v = V_R * E2  # counter-clockwise: T = e2 at s = 0
    a_r = -(V_R**2 / RHO) * E1 + prm.g * E3 + (prm.drag / prm.m) * v
    R = zyx_attitude(a_r / np.linalg.norm(a_r), math.pi / 2)  # yaw = heading of Psi
    tau, omega, diag = ctrl.command(CIRCLE_FIELD, (p, v, R), 0.0, prm)
    # The analytic jacobian on the curve: rounding-level agreement.
    assert np.allclose(diag.psi, v, atol=1e-12)
    assert np.allclose(diag.reference_acceleration, a_r, atol=1e-10)
    assert tau == pytest.approx(prm.m * np.linalg.norm(a_r), rel=1e-10)
    assert diag.attitude_error < 1e-7
    # The central differences of R_r are second order in h = 0.01 s: relative error
    # ~ (v_r h / rho)^2 ~ 1e-5 from the predicted states' departure from the arc; 1e-4
    # absolute on a rate of 0.33 rad/s.
    assert np.allclose(R @ omega, (V_R / RHO) * E3, atol=1e-4)
    assert math.atan2(diag.reference_attitude[1, 0], diag.reference_attitude[0, 0]) == pytest.approx(
        math.atan2(diag.psi[1], diag.psi[0]), abs=1e-9)


def test_on_a_moving_line_the_feedforward_includes_the_time_shift():
    """A line translating at speed u across itself: on it Psi = sqrt(v_r^2 - u^2) e1 + u e2
    is constant along the motion, so R_r does not change and omega_d must be 0. Shifting
    the predicted states in space but not in time (the note's recipe) would evaluate the
    field u h off the moved line and give a spurious rate (about 0.16 rad/s here)."""
    u = 0.6
    line = ParametricCurve(
        lambda s, t: np.stack([s, u * t + 0 * s, 2 + 0 * s], -1), (-100.0, 100.0), closed=False,
        dr_ds=lambda s, t: np.stack([1 + 0 * s, 0 * s, 0 * s], -1),
        d2r_ds2=lambda s, t: np.zeros((s.shape[0], 3)),
        dr_dt=lambda s, t: np.stack([0 * s, u + 0 * s, 0 * s], -1),
    )
    field = VectorField(line, v_r=1.0, gain=ArctanGain(1.0))
    prm = QuadrotorParams()
    t = 3.0
    p = np.array([1.0, u * t, 2.0])
    psi = np.array([math.sqrt(1.0 - u * u), u, 0.0])
    a_r = prm.g * E3 + (prm.drag / prm.m) * psi
    R = zyx_attitude(a_r / np.linalg.norm(a_r), 0.0)
    tau, omega, diag = QuadrotorController().command(field, (p, psi, R), t, prm)
    assert np.allclose(diag.psi, psi, atol=1e-12)
    # dPsi/dt is a central difference with the field's time_step 1e-4 (error ~1e-8), and
    # it enters omega_d divided by 2h = 0.02: 1e-6 rad/s, 5 orders below the wrong recipe.
    assert np.abs(omega).max() < 1e-6
    assert tau == pytest.approx(prm.m * np.linalg.norm(a_r), rel=1e-8)


# ----------------------------------------------------------------------------------------
# Flights without disturbances
# ----------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def line_run():
    return simulate_quadrotor(LINE_FIELD, [-40.0, -1.0, 1.5], 10.0)


def test_line_flight_converges_and_flies_at_v_r(line_run):
    r = line_run
    assert r.status == "success"
    assert isinstance(r, SimulationResult) and isinstance(r, QuadrotorResult)
    # Convergence rate of the field near the line: v_r (2/pi) kf = 1.27 /s; from D0 = 1.1 m
    # the kinematic flow gives D(10) ~ 1e-5 m, the velocity loop (1/k_v = 0.25 s) and
    # attitude loop only delay it: 1e-3 m leaves two orders of margin.
    assert r.distance[-1] < 1e-3
    assert r.distance[0] == pytest.approx(math.hypot(1.0, 0.5), rel=1e-12)
    # The drag is compensated (-f_d/m in a_r): the velocity error has no steady part.
    # A wrong sign would leave 2 c_d v_r/(m k_v) = 0.1 m/s.
    assert np.linalg.norm(r.velocity[-1] - LINE_FIELD.v_r * E1) < 1e-3
    prm = QuadrotorParams()
    assert r.thrust[-1] == pytest.approx(math.hypot(prm.m * prm.g, prm.drag * LINE_FIELD.v_r), rel=1e-4)


def test_result_arrays_are_consistent_with_the_field(line_run):
    r = line_run
    T = r.t.shape[0]
    assert r.t.shape == (T,) and r.x.shape == (T, 3) and r.velocity.shape == (T, 3)
    assert r.attitude.shape == (T, 3, 3) and r.thrust.shape == (T,) and r.body_rate.shape == (T, 3)
    assert T == 401 and r.t[-1] == pytest.approx(10.0)  # 10 s at 25 ms
    for k in (0, 37, 200, T - 1):
        smp = LINE_FIELD.evaluate(r.x[k], r.t[k])
        assert np.allclose(r.command[k], smp.psi, atol=1e-13)
        assert r.distance[k] == pytest.approx(float(smp.distance), abs=1e-13)
    assert np.allclose(r.delta_u_measured, np.linalg.norm(r.command - r.velocity, axis=-1), atol=0)
    prm = QuadrotorParams()
    assert np.all((r.thrust >= prm.min_thrust) & (r.thrust <= prm.max_thrust))
    assert np.all(np.linalg.norm(r.body_rate, axis=-1) <= prm.max_body_rate * (1 + 1e-12))
    assert np.all(r.thrust_disturbance == 0.0) and np.all(r.rate_disturbance == 0.0)  # sigma = 0


@pytest.fixture(scope="module")
def circle_run():
    return simulate_quadrotor(CIRCLE_FIELD, [RHO + 0.5, 0.0, H0], 16.0,
                              controller=QuadrotorController(yaw_mode="velocity"))


def test_circle_distance_decays_at_the_fields_rate(circle_run):
    """Near the curve the kinematic flow gives D' = -v_r G(D) ~ -(2/pi) kf v_r D. The
    velocity and attitude loops are a cascade with faster poles (k_v = 4, k_w = 8), so the
    slowest mode, which dominates after the transient, decays at exactly lambda."""
    r = circle_run
    assert r.status == "success"
    lam = (2 / math.pi) * 1.0 * V_R
    sel = r.t >= 8.0
    slope = np.polyfit(r.t[sel], np.log(r.distance[sel]), 1)[0]
    # The fast modes are below exp(-(4 - 0.64) 8) ~ 1e-12 relative at t = 8 s; the
    # sampled-data error of the slow mode is O((lambda dt)^2) ~ 3e-4: 3 % is generous.
    assert slope == pytest.approx(-lam, rel=0.03)
    assert r.distance[r.t >= 8.0].max() < 0.5 * math.exp(-lam * 6.0)  # below the decay from D0 = 0.5


def test_circle_steady_flight_matches_the_closed_forms(circle_run):
    r = circle_run
    prm = QuadrotorParams()
    # Thrust: m |v_r^2/rho (-r_hat) + g z + c_d v/m|; at the end D ~ 1e-5 m and the
    # velocity error ~1e-7: first-order perturbations of the thrust of that size.
    expected = math.sqrt((prm.m * V_R**2 / RHO) ** 2 + (prm.m * prm.g) ** 2 + (prm.drag * V_R) ** 2)
    assert r.thrust[-1] == pytest.approx(expected, rel=1e-5)
    # The drone turns about the vertical at v_r/rho (velocity yaw): R omega = (v_r/rho) z.
    assert np.allclose(r.attitude[-1] @ r.body_rate[-1], (V_R / RHO) * E3, atol=1e-4)
    assert np.linalg.norm(r.velocity[-1]) == pytest.approx(V_R, rel=1e-4)
    # R stays a rotation along the whole flight (exponential map, rounding only).
    assert ortho_error(r.attitude).max() < 1e-13


# ----------------------------------------------------------------------------------------
# The paper's flight: eq. (57) with the disturbances of Sec. VI-D
# ----------------------------------------------------------------------------------------

# v_r and kf are not printed in the paper. v_r = 1 m/s: the curve's largest curvature is
# 0.78 1/m, so flying it needs at most 0.78 m/s^2 of lateral acceleration, far inside the
# 2 g thrust; a lap (28.8 m) takes 29 s. kf = 3 1/m: the field's convergence rate near the
# curve, (2/pi) kf v_r = 1.9 /s, is half the velocity loop's k_v = 4 /s, itself half the
# attitude loop's k_w = 8 /s: each loop is slower than the one that serves it.
TREFOIL_KF, TREFOIL_VR = 3.0, 1.0
TREFOIL_FIELD = VectorField(trefoil(), v_r=TREFOIL_VR, gain=ArctanGain(TREFOIL_KF))


@pytest.fixture(scope="module")
def trefoil_run():
    # Start at rest on the curve, as in Fig. 10 the distance first grows (the drone is
    # still accelerating) and then converges.
    return simulate_quadrotor(TREFOIL_FIELD, trefoil().evaluate(0.0), 20.0, params=QuadrotorParams(m=0.5),
                              dt=0.025, sigma_tau=1.0, sigma_omega=0.5, seed=0)


def test_trefoil_flight_stays_in_the_tube_of_eq53(trefoil_run):
    r = trefoil_run
    assert r.status == "success"
    assert r.distance[r.t <= 2.0].max() > r.distance[0]  # grows first (Fig. 10)
    # Transient: the initial velocity error (1 m/s) decays as exp(-k_v t) = exp(-20) by
    # t1 = 5 s, far below the noise-driven error; after t1 the measured |Psi - v| is the
    # disturbance delta_u of the kinematic model p' = Psi + delta_u (Prop. 3).
    t1 = 5.0
    delta_u = r.max_delta_u(t1)
    assert delta_u < TREFOIL_VR  # Assumption 5 holds, so a tube exists
    bound = analysis.ultimate_bound(TREFOIL_FIELD.gain, TREFOIL_VR, 0.0, delta_u)  # eq. (53), v_m = 0
    # Independently: eq. (53) for the arctan gain.
    assert bound == pytest.approx(math.tan(math.pi / 2 * delta_u / TREFOIL_VR) / TREFOIL_KF, rel=1e-12)
    after = r.t >= t1
    inside = np.flatnonzero(after & (r.distance <= bound))
    assert inside.size > 0, "the distance never entered the tube"
    # Prop. 3: once inside the tube the state does not leave it (checked at the samples,
    # as the paper does from its logs).
    assert np.all(r.distance[inside[0]:] <= bound)
    # The bound is informative (tens of cm, cf. the 9.6 cm of Fig. 10 with unknown v_r, kf).
    assert bound < 0.5


def test_trefoil_disturbances_have_the_papers_statistics(trefoil_run):
    r = trefoil_run
    d_tau, d_w = r.thrust_disturbance[:-1], r.rate_disturbance[:-1]  # the last sample takes no step
    # 800 draws: the standard error of a standard deviation is sigma/sqrt(2N) = 2.5 % (tau)
    # and 0.7 % (omega, 2400 draws); the mean's is sigma/sqrt(N). Tolerances are 4 SE.
    assert np.std(d_tau) == pytest.approx(1.0, abs=4 * 1.0 / math.sqrt(2 * 800))
    assert np.std(d_w) == pytest.approx(0.5, abs=4 * 0.5 / math.sqrt(2 * 2400))
    assert abs(np.mean(d_tau)) < 4 * 1.0 / math.sqrt(800)
    assert abs(np.mean(d_w)) < 4 * 0.5 / math.sqrt(2400)
    prm = QuadrotorParams()
    assert np.all((r.thrust >= prm.min_thrust) & (r.thrust <= prm.max_thrust))


def test_disturbances_are_deterministic_for_a_seed():
    kw = dict(sigma_tau=1.0, sigma_omega=0.5, dt=0.025)
    a = simulate_quadrotor(LINE_FIELD, [0.0, -1.0, 1.5], 0.5, seed=7, **kw)
    b = simulate_quadrotor(LINE_FIELD, [0.0, -1.0, 1.5], 0.5, seed=7, **kw)
    c = simulate_quadrotor(LINE_FIELD, [0.0, -1.0, 1.5], 0.5, seed=8, **kw)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.thrust_disturbance, b.thrust_disturbance)
    assert not np.array_equal(a.x, c.x)


# ----------------------------------------------------------------------------------------
# How runs end: infeasible, diverged, step limit, end reached
# ----------------------------------------------------------------------------------------

def test_a_drone_that_cannot_hover_is_infeasible_up_front():
    prm = QuadrotorParams(max_thrust=0.9 * 0.5 * 9.81)
    r = simulate_quadrotor(LINE_FIELD, [0.0, -1.0, 1.5], 5.0, params=prm)
    assert r.status == "infeasible" and "hover" in r.message
    assert r.t.shape == (1,) and not r.success


def _circle_speed_limit(prm, rho):
    """The v with m |v^2/rho (-r_hat) + g z + c_d v T/m| = max_thrust (steady flight on the circle)."""
    return brentq(lambda v: prm.m * math.sqrt((v * v / rho) ** 2 + prm.g**2 + (prm.drag * v / prm.m) ** 2)
                  - prm.max_thrust, 0.0, 100.0)


@pytest.mark.parametrize("v_r, expected", [(5.0, "success"), (10.0, "infeasible")])
def test_a_speed_beyond_the_thrust_limit_is_infeasible(v_r, expected):
    prm = QuadrotorParams()
    v_max = _circle_speed_limit(prm, RHO)  # 7.1 m/s for 2 m g of thrust on a 3 m circle
    assert (v_r < v_max) == (expected == "success")
    field = VectorField(circle(RHO, center=(0.0, 0.0, 10.0)), v_r=v_r, gain=ArctanGain(1.0))
    r = simulate_quadrotor(field, [RHO, 0.0, 10.0], 6.0, v0=[0.0, v_r, 0.0], params=prm,
                           controller=QuadrotorController(yaw_mode="velocity"))
    assert r.status == expected, r.message
    if expected == "success":
        assert r.distance[-1] < 1e-3  # feasible: it settles on the circle
    else:
        assert "thrust" in r.message
        assert np.all(np.isfinite(r.x))


def _accelerating_circle(rate):
    """A circle whose centre moves along x with speed ``rate * t``."""
    return ParametricCurve(
        lambda s, t: np.stack([3 * np.cos(s) + 0.5 * rate * t * t, 3 * np.sin(s), 2 + 0 * s], -1),
        (0.0, 2 * np.pi), closed=True,
        dr_ds=lambda s, t: np.stack([-3 * np.sin(s), 3 * np.cos(s), 0 * s], -1),
        d2r_ds2=lambda s, t: np.stack([-3 * np.cos(s), -3 * np.sin(s), 0 * s], -1),
        dr_dt=lambda s, t: np.stack([rate * t + 0 * s, 0 * s, 0 * s], -1),
    )


def test_a_curve_that_outruns_the_drone_ends_the_run_as_infeasible():
    field = VectorField(_accelerating_circle(1.0), v_r=1.0, gain=ArctanGain(1.0))
    r = simulate_quadrotor(field, [3.5, 0.0, 2.0], 3.0)
    assert r.status == "infeasible" and "Assumption 3" in r.message
    assert 0.9 < r.t[-1] < 3.0  # the curve's speed reaches v_r = 1 m/s after t = 1 s


def test_a_curve_too_fast_from_the_start_raises():
    field = VectorField(
        ParametricCurve(lambda s, t: np.stack([3 * np.cos(s) + 2 * t, 3 * np.sin(s), 2 + 0 * s], -1)),
        v_r=1.0, gain=ArctanGain(1.0))
    with pytest.raises(AssumptionError):
        simulate_quadrotor(field, [3.5, 0.0, 2.0], 1.0)


def test_unstable_gains_end_as_diverged_not_as_a_crash():
    # k_v dt = 50 >> 2: the sampled velocity loop is unstable; with unbounded actuators
    # the state grows geometrically.
    prm = QuadrotorParams(max_thrust=1e12, max_body_rate=1e6)
    field = VectorField(circle(3.0, center=(0.0, 0.0, 2.0)), v_r=1.0, gain=ArctanGain(1.0))
    r = simulate_quadrotor(field, [3.0, 0.0, 2.5], 5.0, params=prm, controller=QuadrotorController(k_v=2000.0))
    assert r.status == "diverged"
    assert r.t.shape[0] < 201 and np.all(np.isfinite(r.x)) and np.all(np.isfinite(r.velocity))


def test_the_step_cap_ends_the_run():
    r = simulate_quadrotor(LINE_FIELD, [0.0, -1.0, 1.5], 1.0, max_steps=5)
    assert r.status == "step limit" and not r.success
    assert r.t.shape == (6,) and r.t[-1] == pytest.approx(5 * 0.025)


def test_the_end_of_an_open_curve_ends_the_run():
    field = VectorField(segment([0.0, 0.0, 2.0], [2.0, 0.0, 2.0]), v_r=1.0, gain=ArctanGain(2.0))
    r = simulate_quadrotor(field, [0.0, 0.0, 2.0], 5.0, v0=[1.0, 0.0, 0.0])
    assert r.status == "end reached" and r.success
    # Flying the 2 m segment at about v_r = 1 m/s: the end is reached after about 2 s.
    assert 1.7 < r.t[-1] < 2.5
    assert r.x[-1, 0] > 1.9
