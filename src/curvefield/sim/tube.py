"""The tube a finished run was guaranteed to stay in (Prop. 3, eqs. 32 and 53).

For the integrator robot ``x' = Psi + delta_u`` the bound ``Delta_u`` is known before
the run and :func:`~curvefield.sim.simulate_integrator` already reports the tube. For a
robot with dynamics (the quadrotor of eq. 56) the kinematic model ``p' = Psi + delta_u``
holds with ``delta_u = v - Psi``, and ``Delta_u`` is measured as in Sec. VI-C: the
largest ``|Psi - v|`` after the initial transient. :func:`predicted_tube` does both.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import analysis
from .._validate import as_nonnegative
from ..errors import AssumptionError
from ..field import VectorField
from .result import SimulationResult

__all__ = ["TubeEstimate", "predicted_tube", "SETTLE_TIME"]

#: The transient ends this long after the arrival at the curve, s (20 time constants of
#: the quadrotor's default k_v = 4 1/s velocity loop).
SETTLE_TIME = 5.0
# A settled window shorter than this fraction of the run is too short to measure in:
# the window then starts at the arrival.
_MIN_WINDOW_FRACTION = 0.1


@dataclass(frozen=True)
class TubeEstimate:
    """The tube of eq. (32) for one run and the numbers it was computed from.

    Attributes
    ----------
    radius : float or None
        ``G^-1(Delta_u / (v_r - v_m))`` (eq. 32; eq. 53 for the arctan gain), in length
        units; 0 for an undisturbed integrator (the robot converges to the curve,
        Prop. 2); None when no tube is guaranteed (see ``note``).
    delta_u : float or None
        The bound ``Delta_u`` used (given to the integrator, or measured).
    v_m : float
        The curve's local speed (Assumption 3, eq. 8).
    window_start : float or None
        The time from which the run counts as converged: the integrator's entry into
        the tube, or the end of a measured transient; None if it never converged.
    max_distance : float or None
        The largest distance ``D`` recorded from ``window_start`` on.
    note : str
        How ``Delta_u`` was obtained, or why there is no tube.
    """

    radius: float | None
    delta_u: float | None
    v_m: float
    window_start: float | None
    max_distance: float | None
    note: str


def predicted_tube(result: SimulationResult, field: VectorField, *, v_m: float | None = None,
                   settle: float = SETTLE_TIME) -> TubeEstimate:
    """The tube radius of eq. (32) for a finished run, with ``Delta_u`` given or measured.

    Parameters
    ----------
    result : SimulationResult
        An :class:`~curvefield.sim.IntegratorResult` (its ``tube_radius``, ``delta_u``
        and ``v_m`` are used as they are), or a result with ``velocity (T, n)`` such as
        :class:`~curvefield.sim.QuadrotorResult`: then ``Delta_u`` is the largest
        ``|Psi - v|`` after the transient (Sec. VI-C).
    field : VectorField
        The field the run followed.
    v_m : float, optional
        The curve's local speed. Default: :func:`~curvefield.analysis.local_speed` over
        33 times of the run (0 for a static curve), or the integrator's own.
    settle : float
        Length of the transient after the arrival, s (>= 0). The arrival is the first
        sample with ``D <= G^-1(1/2)`` (where convergence and traversal weigh the same:
        ``1/kf`` for the arctan gain) and ``|Psi - v| <= v_r / 2``.

    Returns
    -------
    TubeEstimate

    Examples
    --------
    >>> from curvefield import ArctanGain, VectorField
    >>> from curvefield.curves import circle
    >>> from curvefield.sim import BoundedRandom, simulate_integrator
    >>> f = VectorField(circle(2.0), v_r=1.0, gain=ArctanGain(2.0))
    >>> res = simulate_integrator(f, [4.0, 0.0], 10.0, dt=0.05, disturbance=BoundedRandom(0.3), seed=1)
    >>> est = predicted_tube(res, f)
    >>> round(est.radius, 4), est.max_distance < est.radius  # tan(pi/2 * 0.3) / 2, eq. (53)
    (0.2548, True)
    """
    if not isinstance(result, SimulationResult):
        raise TypeError(f"result must be a SimulationResult, got {type(result).__name__}")
    if not isinstance(field, VectorField):
        raise TypeError(f"field must be a VectorField, got {type(field).__name__}")
    settle = as_nonnegative(settle, "settle")
    if v_m is not None:
        v_m = as_nonnegative(v_m, "v_m")
    if hasattr(result, "tube_radius") and hasattr(result, "delta_u"):
        return _given(result, field, v_m)
    velocity = getattr(result, "velocity", None)
    if velocity is None:
        return TubeEstimate(None, None, _local_speed(field, result, v_m), None, None,
                            "no Delta_u: the result has neither a known bound nor the performed velocity")
    return _measured(result, field, np.asarray(velocity, dtype=np.float64), v_m, settle)


def _local_speed(field, result, v_m):
    if v_m is not None:
        return v_m
    if field.curve.is_static:
        return 0.0
    start, end = field.curve_time(float(result.t[0])), field.curve_time(float(result.t[-1]))
    return analysis.local_speed(field.curve, np.linspace(start, end, 33), end_fade=field.end_fade)


def _given(result, field, v_m):
    v_m_run = float(result.v_m) if v_m is None else v_m
    du = result.delta_u
    if du is None:  # no disturbance: Prop. 2, D -> 0
        if v_m_run < field.v_r:
            return TubeEstimate(0.0, 0.0, v_m_run, float(result.t[0]), float(np.max(result.distance)),
                                "no disturbance: the robot converges to the curve (Prop. 2)")
        return TubeEstimate(None, None, v_m_run, None, None,
                            f"v_m = {v_m_run:.6g} >= v_r = {field.v_r:.6g} (Assumption 3 fails)")
    radius = result.tube_radius if v_m is None else _radius(field, v_m_run, float(du))[0]
    note = f"Delta_u = {float(du):.6g} from the disturbance's bound (Prop. 3)"
    if radius is None:
        return TubeEstimate(None, float(du), v_m_run, None, None, note + "; Assumption 3 or 5 fails: no tube")
    start = result.entered_tube_at if v_m is None else _entry(result.t, result.distance, radius)
    dmax = None if start is None else float(np.max(result.distance[result.t >= start]))
    return TubeEstimate(float(radius), float(du), v_m_run, start, dmax, note)


def _radius(field, v_m, du):
    try:
        return analysis.ultimate_bound(field.gain, field.v_r, v_m, du), ""
    except AssumptionError as exc:
        return None, str(exc)


def _entry(t, D, radius):
    outside = np.flatnonzero(D >= radius)
    if outside.size == 0:
        return float(t[0])
    if outside[-1] < D.shape[0] - 1:
        return float(t[outside[-1] + 1])
    return None


def _measured(result, field, velocity, v_m, settle):
    t, D = np.asarray(result.t), np.asarray(result.distance)
    err = np.linalg.norm(np.asarray(result.command) - velocity, axis=-1)
    v_m = _local_speed(field, result, v_m)
    near = float(field.gain.inverse(0.5))
    ok = (D <= near) & (err <= 0.5 * field.v_r)
    if not ok.any():
        return TubeEstimate(None, None, v_m, None, None,
                            f"the robot never came within G^-1(1/2) = {near:.3g} of the curve with |Psi - v| <= "
                            "v_r/2: no converged part of the run to measure Delta_u in")
    t_c = float(t[int(np.argmax(ok))])
    start = t_c + settle
    if np.count_nonzero(t >= start) < max(2, _MIN_WINDOW_FRACTION * t.shape[0]):
        start = t_c
    sel = t >= start
    du = float(np.max(err[sel]))
    radius, why = _radius(field, v_m, du)
    note = f"Delta_u = max |Psi - v| = {du:.6g} measured for t >= {start:.6g} (arrival at {t_c:.6g})"
    if radius is None:
        note += f"; no tube: {why}"
    return TubeEstimate(None if radius is None else float(radius), du, v_m, start, float(np.max(D[sel])), note)
