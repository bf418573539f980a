"""Figs. 11-12: the 6-DOF KUKA arm following a curve in its joint space, on the torus (Sec. VI-E).

The task-space circle (vertical plane, tool horizontal along the circle's normal) is mapped
to a closed curve ``C`` on the 6-torus by IK continuation
(:func:`curvefield.sim.manipulator.plan_joint_path`); the field of eq. (25) on ``C`` drives
a MuJoCo model of a KR 5 class arm through a computed-torque velocity loop, from all joints
at 0 (the arm stretched straight up, a singular configuration), as in the paper.

- ``fig11_manipulator.png``: the tool's path in task space with the target circle, the tool
  axis at a few instants, and the arm at the start and at the end (the paper's Fig. 11,
  right).
- ``fig12_manipulator.png``: top, ``D`` in joint space (eqs. 58-63) against time; bottom,
  the six joint angles (the paper's Fig. 12).
"""

from __future__ import annotations

import math
import pathlib

import numpy as np

from . import new_figure, row, save_figure

__all__ = ["run"]

NAME = "manipulator"
TWO_PI = 2.0 * math.pi
# Simulated time: convergence takes ~4.5 s, a lap of C (two circles) ~8.3 s at v_r = 1 rad/s.
_DURATION_QUICK = 14.0
_DURATION_FULL = 30.0
_CONVERGED_AFTER = 6.0  # s: the window in which "after convergence" numbers are taken
_V_R = 1.0  # rad/s
_KF = 5.0  # 1/rad


def run(out_dir: pathlib.Path, quick: bool, seed: int, *, progress=None) -> dict:
    """Run the manipulator example and write ``fig11_manipulator.png`` and ``fig12_manipulator.png``.

    Parameters
    ----------
    out_dir : pathlib.Path
        Where the figures are written (must exist).
    quick : bool
        14 s of simulated time instead of 30 s (more than one lap of ``C`` either way).
    seed : int
        Unused: the example is deterministic (no disturbance, as in the paper).
    progress : callable, optional
        ``progress(fraction, note)``.

    Returns
    -------
    dict
        ``"files"``, ``"numbers"`` (report rows), ``"text"``, and ``"values"``: the raw
        numbers (``max_distance_after_convergence`` rad, ``final_tool_distance`` m,
        ``final_tool_tilt_deg``, ``laps``, ``convergence_time`` s, ``max_joint6`` rad,
        ``max_delta_u`` rad/s, ``tube_radius`` rad).
    """
    from .. import analysis
    from ..gains import ArctanGain
    from ..sim import manipulator as arm

    out_dir = pathlib.Path(out_dir)
    tell = progress if progress is not None else (lambda fraction, note="": None)
    tell(0.0, "IK along the circle")
    path = arm.plan_joint_path()
    if not path.success:
        raise RuntimeError(f"the default task has no closed joint path: {path.message}")
    duration = _DURATION_QUICK if quick else _DURATION_FULL
    tell(0.1, f"simulating {duration:g} s")
    res = arm.simulate_manipulator(duration, path=path, v_r=_V_R, kf=_KF)
    if res.status != "success":
        raise RuntimeError(f"the simulation ended with status {res.status!r}: {res.message}")
    tell(0.8, "figures")

    late = res.t >= _CONVERGED_AFTER
    d_late = float(np.max(res.distance[late]))
    delta_u = float(np.max(res.delta_u_measured[late]))
    tube = analysis.ultimate_bound(ArctanGain(_KF), v_r=_V_R, v_m=0.0, delta_u=delta_u)
    below = np.flatnonzero(res.distance >= 1e-3)
    t_conv = float(res.t[below[-1] + 1]) if below.size and below[-1] + 1 < res.t.size else float(res.t[0])
    values = dict(
        max_distance_after_convergence=d_late,
        final_tool_distance=float(res.tool_distance[-1]),
        max_tool_distance_after_convergence=float(np.max(res.tool_distance[late])),
        final_tool_tilt_deg=float(np.degrees(res.tool_tilt[-1])),
        laps=int(res.laps),
        convergence_time=t_conv,
        max_joint6=float(np.max(res.x[:, 5])),
        max_delta_u=delta_u,
        tube_radius=float(tube),
    )

    files = [_figure11(res, path, arm, out_dir), _figure12(res, tube, out_dir)]
    tell(1.0, "done")
    numbers = [
        row(NAME, "circle laps per lap of C (Sec. VI-E)", 2, values["laps"], "",
            "the tool rolls half a turn about its axis per circle, so C closes after two circles"),
        row(NAME, f"max D in joint space for t >= {_CONVERGED_AFTER:g} s (Fig. 12 top)", None,
            d_late, "rad", f"below the tube of eq. (32) for the measured |Psi - qdot| <= {delta_u:.2g} rad/s: "
                           f"{tube:.2g} rad"),
        row(NAME, "time until D < 1e-3 rad from the stretched start", None, t_conv, "s",
            f"v_r = {_V_R:g} rad/s, kf = {_KF:g} 1/rad"),
        row(NAME, "final tool distance to the circle", None, values["final_tool_distance"], "m",
            "MuJoCo dynamics, computed-torque velocity loop at 500 Hz, field at 100 Hz"),
        row(NAME, "final tool tilt from the horizontal", None, values["final_tool_tilt_deg"], "deg",
            "the paper: the tool is parallel to the ground (Fig. 11)"),
        row(NAME, "largest joint 6 angle", None, values["max_joint6"], "rad",
            "the paper's x_5 exceeds 2 pi; here joint 6 winds, D on the torus is unaffected"),
    ]
    text = [
        "The arm is a MuJoCo model of a KUKA KR 5 class arm built from the DH table of "
        "roboticstoolbox-python's `models.DH.KR5` (masses and inertias assumed; see "
        "`curvefield/sim/assets/kr_arm.xml`). The circle (centre (0.9, 0, 0.5) m, radius 0.2 m, "
        "plane x = 0.9 m) is mapped to joint space by damped-least-squares IK with warm starts; "
        f"the joint path closes on the torus after {values['laps']} circles (joint 6 winds once). "
        "The field's joint speeds are the reference of a computed-torque velocity loop "
        "(`mj_inverse`, k_v = 30 1/s, acceleration feedforward). The paper used CoppeliaSim and a "
        "KUKA arm whose dimensions it does not give, so only the qualitative behaviour is compared."
    ]
    return {"files": files, "numbers": numbers, "text": text, "values": values}


def _figure11(res, path, arm, out_dir):
    fig = new_figure((11.0, 5.5))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    th = np.linspace(0.0, TWO_PI, 200)
    circle = path.task.point(th)
    ax.plot(*circle.T, "k--", lw=1.2, label="target circle")
    ax.plot(*res.tool_position.T, color="c", lw=1.5, label="tool path")
    late = np.flatnonzero(res.t >= _CONVERGED_AFTER)
    picks = late[np.linspace(0, late.size - 1, 8).astype(int)] if late.size else []
    for i, k in enumerate(picks):
        p, a = res.tool_position[k], res.tool_axis[k]
        ax.quiver(*p, *(0.15 * a), color="b", lw=1.5, arrow_length_ratio=0.25,
                  label="tool axis" if i == 0 else None)
    for q, style, lab in ((res.x[0], ":", "arm at t = 0 (singular)"),
                          (res.x[-1], "-", f"arm at t = {res.t[-1]:.3g} s")):
        pts = arm.frame_origins(q)
        ax.plot(*pts.T, color="tab:orange", ls=style, lw=3, marker="o", ms=3, label=lab)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_xlim(-0.2, 1.2)
    ax.set_ylim(-0.7, 0.7)
    ax.set_zlim(0.0, 1.8)
    ax.set_box_aspect((1.4, 1.4, 1.8))
    ax.view_init(elev=18, azim=-60)
    ax.set_title("tool path of the KR arm (tool axis in blue)")
    ax.legend(loc="upper left", fontsize=8)

    # The circle's plane, seen along the tool axis: coordinates (u, v) about the centre.
    side = fig.add_subplot(1, 2, 2)
    u, v, _ = path.task.basis
    w = res.tool_position - np.array(path.task.centre)
    side.plot(w @ u, w @ v, color="c", lw=1.2, label="tool path (all)")
    if late.size:
        side.plot(w[late] @ u, w[late] @ v, color="tab:blue", lw=1.0, label=f"tool path, t >= {_CONVERGED_AFTER:g} s")
    c = circle - np.array(path.task.centre)
    side.plot(c @ u, c @ v, "k--", lw=1.0, label="target circle")
    r = path.task.radius
    side.set_xlim(-1.8 * r, 1.8 * r)
    side.set_ylim(-1.8 * r, 2.2 * r)
    side.set_aspect("equal")
    side.set_xlabel("u (horizontal, in the plane) [m]")
    side.set_ylabel("v (up) [m]")
    side.set_title(f"in the circle's plane (after t = {_CONVERGED_AFTER:g} s: max "
                   f"{1e3 * float(np.max(res.tool_distance[late])) if late.size else float('nan'):.2g} mm off)")
    side.legend(fontsize=8, loc="upper right")
    side.grid(True, alpha=0.3)
    fig.suptitle("Fig. 11: the KR arm drawing a circle in a vertical plane, tool parallel to the ground")
    fig.tight_layout()
    return save_figure(fig, out_dir, "fig11_manipulator.png")


def _figure12(res, tube, out_dir):
    fig = new_figure((7.0, 6.5))
    top, bottom = fig.subplots(2, 1, sharex=True)
    top.semilogy(res.t, np.maximum(res.distance, 1e-12), color="tab:blue", label="D (joint space, torus)")
    top.axhline(tube, color="tab:red", lw=1, label="tube radius, eq. (32), measured delta_u")
    top.set_ylabel("D [rad]")
    top.legend(fontsize=8)
    top.grid(True, which="both", alpha=0.3)
    for i in range(res.x.shape[1]):
        bottom.plot(res.t, res.x[:, i], label=f"x_{i + 1}")
    bottom.axhline(TWO_PI, color="gray", lw=0.8, ls="--")
    bottom.set_xlabel("t [s]")
    bottom.set_ylabel("joint angle [rad]")
    bottom.legend(ncol=6, fontsize=8, loc="upper left")
    bottom.grid(True, alpha=0.3)
    fig.suptitle("Fig. 12: distance in joint space (top) and joint angles (bottom)")
    fig.tight_layout()
    return save_figure(fig, out_dir, "fig12_manipulator.png")
