"""The field near the two ends of an open (bounded) curve: the fade weights.

The paper assumes open curves are unbounded (Assumption 1). A bounded one has a final
end, where the robot must stop, and a first end, behind which the closest point is
pinned. Two weights of the closest point's parameter ``s*`` make the field continuous
(Lipschitz) across the ends' normal planes:

- ``w``, the traversal's weight: ``Psi_H = w H(D) T*``. It is 1 except over the last
  ``end_fade`` before the final end, where it falls smoothly to 0, so the robot slows
  down and comes to rest at the end instead of running past it.
- ``beta``, the weight of the feedforward's projection: ``Psi_T = v - beta (T* . v) T*``
  with ``v`` the closest point's velocity. It is 1 (``Psi_T = Pi_T v``, eq. 21) except
  within ``end_fade`` of either end, and 0 at an end, where ``s*`` cannot move and the
  endpoint's whole velocity is fed forward (``-dD/dt`` with ``s*`` fixed).

Both are made of the profile ``phi(u) = u (2 - u)`` for ``0 <= u <= 1`` and 1 beyond:
``phi(0) = 0``, ``phi'(0) = 2`` (a robot on the curve approaches the end exponentially,
without overshoot) and ``phi(1) = 1``, ``phi'(1) = 0`` (the weight joins 1 with a
continuous slope). ``u`` is the parameter distance to the end divided by the zone's
width in ``s``: ``end_fade / |dr/ds|`` at that end, so that ``end_fade`` is a length
along the curve for a parametrization of constant speed near the end (arc length, a
segment, a chord-length spline), or, by default, 5 % of the parameter range.
"""

from __future__ import annotations

import numpy as np

from .errors import DegenerateCurveError

__all__ = ["END_FADE_FRACTION", "fade", "fade_float", "fade_slope", "fade_widths", "end_weights"]

#: The default zone of each end: this fraction of the parameter range ``s1 - s0``.
END_FADE_FRACTION = 0.05


def fade(u: np.ndarray) -> np.ndarray:
    """The profile ``phi(u)``: ``u (2 - u)`` on ``[0, 1]``, 1 above (``u >= 0``)."""
    u = np.minimum(np.maximum(u, 0.0), 1.0)
    return u * (2.0 - u)


def fade_float(u: float) -> float:
    """:func:`fade` on a Python float (the one-point call's arithmetic)."""
    u = min(max(u, 0.0), 1.0)
    return u * (2.0 - u)


def fade_slope(u: np.ndarray) -> np.ndarray:
    """``phi'(u)``: ``2 - 2 u`` on ``[0, 1)``, 0 from 1 on."""
    return np.where(u < 1.0, 2.0 - 2.0 * np.maximum(u, 0.0), 0.0)


def fade_widths(curve, t: float, end_fade: float | None, reverse: bool) -> tuple[float, float]:
    """``(width at the final end, width at the first end)``, in units of ``s``.

    ``end_fade`` None: ``END_FADE_FRACTION (s1 - s0)`` each. A length: ``end_fade``
    divided by ``|dr/ds|`` at that end (time ``t``).

    Raises
    ------
    DegenerateCurveError
        The tangent vanishes at an end (no length per unit of ``s`` there).
    """
    s0, s1 = curve.s_range
    if end_fade is None:
        width = END_FADE_FRACTION * (s1 - s0)
        return width, width
    speed = np.linalg.norm(curve._dr_ds(np.array([s0, s1]), t), axis=-1)
    with np.errstate(divide="ignore", over="ignore"):
        widths = end_fade / speed
    if not np.all(np.isfinite(widths)):
        k = int(np.flatnonzero(~np.isfinite(widths))[0])
        raise DegenerateCurveError(
            f"the curve's tangent vanishes at its end s = {(s0, s1)[k]!r}, t = {t!r} (|dr/ds| = {speed[k]:.3g}): "
            "end_fade, a length, has no width in s there; pass end_fade=None (a fraction of the parameter range)"
        )
    first, final = float(widths[0]), float(widths[1])
    return (first, final) if reverse else (final, first)


def end_weights(curve, s: np.ndarray, t: float, end_fade: float | None, reverse: bool, *,
                slopes: bool = False) -> tuple[np.ndarray, ...]:
    """The weights ``(w, beta)`` at ``s (N,)``, and with ``slopes`` their ``s``-derivatives.

    Returns ``(w, beta)`` or ``(w, beta, dw/ds, dbeta/ds)``, each ``(N,)``. A closed
    curve has no ends: ``w = beta = 1``.
    """
    if curve.closed:
        one = np.ones(s.shape)
        return (one, one, 0.0 * one, 0.0 * one) if slopes else (one, one)
    s0, s1 = curve.s_range
    final_width, first_width = fade_widths(curve, t, end_fade, reverse)
    sign = -1.0 if reverse else 1.0
    final, first = (s0, s1) if reverse else (s1, s0)
    u_end = sign * (final - s) / final_width
    u_start = sign * (s - first) / first_width
    w, w_start = fade(u_end), fade(u_start)
    beta = w * w_start
    if not slopes:
        return w, beta
    dw = fade_slope(u_end) * (-sign / final_width)
    dbeta = dw * w_start + w * fade_slope(u_start) * (sign / first_width)
    return w, beta, dw, dbeta
