"""Fly a point robot (x' = Psi(x, t)) onto the figure-eight of eq. (54).

The paper's Sec. VI-C1 set-up: v_r = 1.2 m/s, G = (2/pi) atan(kf D) with kf = 2 /m,
initial condition x(0) = [-8.2, -16.1, 4.7] m, 95 s. Prints the distance to the curve
over time; with no disturbance it converges to zero (Prop. 2).

    python examples/follow_figure_eight.py
"""

from __future__ import annotations

import numpy as np

from curvefield import ArctanGain, VectorField
from curvefield.curves import figure_eight


def rk4_step(field: VectorField, x: np.ndarray, t: float, dt: float) -> np.ndarray:
    k1 = field(x, t)
    k2 = field(x + 0.5 * dt * k1, t + 0.5 * dt)
    k3 = field(x + 0.5 * dt * k2, t + 0.5 * dt)
    k4 = field(x + dt * k3, t + dt)
    return x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def main() -> int:
    field = VectorField(figure_eight(), v_r=1.2, gain=ArctanGain(kf=2.0))
    x = np.array([-8.2, -16.1, 4.7])
    dt, duration, report_every = 0.05, 95.0, 5.0
    steps = int(round(duration / dt))
    per_report = int(round(report_every / dt))
    print("figure-eight of eq. (54), v_r = 1.2 m/s, kf = 2 /m, x0 = [-8.2, -16.1, 4.7] m")
    print(f"{'t [s]':>7}  {'D [m]':>10}  {'|Psi| [m/s]':>11}")
    for k in range(steps + 1):
        t = k * dt
        if k % per_report == 0:
            sample = field.evaluate(x, t)
            print(f"{t:7.1f}  {float(sample.distance):10.3e}  {float(np.linalg.norm(sample.psi)):11.6f}")
        x = rk4_step(field, x, t, dt)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
