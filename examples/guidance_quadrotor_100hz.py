"""A 100 Hz control loop with the field in it: the quadrotor of eq. (56) on the curve of eq. (57).

Each tick (10 ms) the loop

1. asks the robot's :class:`curvefield.Guidance` for the velocity command
   ``Psi(p, t)`` (eq. 25); the guidance keeps the last command, which breaks ties
   between equally close closest points (Sec. III, item 3), and the last ``s*``;
2. gives the state to :class:`curvefield.sim.QuadrotorController` (Sec. VI-D), which
   needs the field's derivatives for its feedforward and so evaluates the field too:
   ``prev=command`` makes it use the branch the guidance chose, so its ``Psi`` is the
   guidance's command;
3. holds the thrust and body rates (plus the noise of Sec. VI-D) for 10 ms in
   :func:`curvefield.sim.quadrotor_step`.

After the flight, ``Delta_u`` is measured as in Sec. VI-C, the largest ``|Psi - v|``
after the transient, and eq. (53) turns it into the radius of the tube the drone must
stay in: ``tan(pi/2 Delta_u / v_r) / kf`` (the curve is static, ``v_m = 0``).

    python examples/guidance_quadrotor_100hz.py            # 60 s flight
    python examples/guidance_quadrotor_100hz.py --quick    # 12 s
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass

import numpy as np

from curvefield import ArctanGain, Guidance, VectorField, analysis
from curvefield.curves import trefoil
from curvefield.sim import QuadrotorController, QuadrotorParams, QuadrotorState, quadrotor_step

RATE_HZ = 100.0
V_R, KF = 1.0, 3.0  # as in the reproduction of Figs. 9-10 (m/s, 1/m)
SIGMA_TAU, SIGMA_OMEGA = 1.0, 0.5  # Sec. VI-D: thrust noise (N), body-rate noise per axis (rad/s)
MASS = 0.5  # kg, Sec. VI-D
START_OFFSET = (0.6, -0.4, 0.5)  # m, from r(0): the drone starts off the curve, at rest, level
SETTLE = 5.0  # s after the arrival at the curve: 20 time constants of the k_v = 4 1/s velocity loop
DURATION, QUICK_DURATION = 60.0, 12.0


@dataclass(frozen=True)
class Flight:
    """The log of one flight, one row per tick, and the numbers of eq. (53)."""

    t: np.ndarray  # (T,) s
    position: np.ndarray  # (T, 3) m
    velocity: np.ndarray  # (T, 3) m/s
    command: np.ndarray  # (T, 3) the guidance's Psi, m/s
    s: np.ndarray  # (T,) s* of the guidance
    distance: np.ndarray  # (T,) D, m
    controller_mismatch: float  # max |controller's Psi - guidance's command|
    window_start: float  # s: the converged part of the flight starts here
    delta_u: float  # m/s, max |Psi - v| over the window
    tube: float  # m, eq. (53)
    max_distance: float  # m, max D over the window


def fly(duration: float, seed: int = 0, sigma_tau: float = SIGMA_TAU, sigma_omega: float = SIGMA_OMEGA) -> Flight:
    """Fly ``duration`` seconds at 100 Hz with the guidance in the loop."""
    curve = trefoil()
    field = VectorField(curve, v_r=V_R, gain=ArctanGain(KF))
    guide = Guidance(field)
    controller = QuadrotorController()
    params = QuadrotorParams(m=MASS)
    rng = np.random.default_rng(seed)
    dt = 1.0 / RATE_HZ
    ticks = int(round(duration * RATE_HZ)) + 1
    state = QuadrotorState(curve.evaluate(0.0) + np.array(START_OFFSET), np.zeros(3), np.eye(3))
    log = {k: np.empty((ticks, 3)) for k in ("position", "velocity", "command")}
    t_log, s_log, d_log = np.empty(ticks), np.empty(ticks), np.empty(ticks)
    mismatch = 0.0
    for k in range(ticks):  # one control period per tick
        t = k * dt
        command = guide.command(state.position, t)
        thrust, rate, diag = controller.command(field, state, t, params, prev=command)
        mismatch = max(mismatch, float(np.max(np.abs(diag.psi - command))))
        t_log[k], s_log[k], d_log[k] = t, guide.s, float(guide.last.distance)
        log["position"][k], log["velocity"][k], log["command"][k] = state.position, state.velocity, command
        noise_tau, noise_rate = sigma_tau * rng.standard_normal(), sigma_omega * rng.standard_normal(3)
        state = quadrotor_step(state, thrust + noise_tau, rate + noise_rate, dt, params)

    # Sec. VI-C: Delta_u from the commanded and the performed velocity after the transient.
    error = np.linalg.norm(log["command"] - log["velocity"], axis=1)
    arrived = (d_log <= 1.0 / KF) & (error <= 0.5 * V_R)
    if not arrived.any():
        raise RuntimeError("the drone never reached the curve: no converged part of the flight to measure")
    start = float(t_log[int(np.argmax(arrived))]) + SETTLE
    if start > t_log[-1] - 1.0:
        raise RuntimeError(f"the flight of {duration:g} s is too short to leave {SETTLE:g} s of transient")
    window = t_log >= start
    delta_u = float(np.max(error[window]))
    tube = analysis.ultimate_bound(field.gain, V_R, 0.0, delta_u)  # eq. (53), static curve: v_m = 0
    return Flight(t=t_log, position=log["position"], velocity=log["velocity"], command=log["command"], s=s_log,
                  distance=d_log, controller_mismatch=mismatch, window_start=start, delta_u=delta_u, tube=tube,
                  max_distance=float(np.max(d_log[window])))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help=f"a {QUICK_DURATION:g} s flight")
    parser.add_argument("--seed", type=int, default=0, help="seed of the noise (default: 0)")
    args = parser.parse_args(argv)
    duration = QUICK_DURATION if args.quick else DURATION
    flight = fly(duration, seed=args.seed)
    print(f"quadrotor on eq. (57), {RATE_HZ:g} Hz, v_r = {V_R} m/s, kf = {KF} 1/m, {duration:g} s, "
          f"noise sigma_tau = {SIGMA_TAU} N, sigma_omega = {SIGMA_OMEGA} rad/s")
    print(f"{'t [s]':>7}  {'D [m]':>8}  {'s*':>6}  {'|Psi - v| [m/s]':>15}")
    for k in range(0, flight.t.shape[0], int(RATE_HZ)):  # once a second
        err = float(np.linalg.norm(flight.command[k] - flight.velocity[k]))
        print(f"{flight.t[k]:7.1f}  {flight.distance[k]:8.4f}  {flight.s[k]:6.3f}  {err:15.4f}")
    inside = flight.max_distance < flight.tube
    print(f"after t = {flight.window_start:.2f} s: Delta_u = {flight.delta_u:.3f} m/s, tube of eq. (53) "
          f"{flight.tube:.3f} m, largest D {flight.max_distance:.3f} m: "
          + ("inside the tube" if inside else "OUTSIDE the tube"))
    return 0 if inside else 1


if __name__ == "__main__":
    sys.exit(main())
