"""The paper's guarantees as numbers: local speed, tube radius, entry time, singular points.

- :func:`local_speed`: ``v_m`` of Assumption 3 (eq. 8).
- :func:`ultimate_bound`: radius of the invariant tube ``I(t)`` (eq. 32; eq. 53 for the
  arctan gain) under a disturbance of norm below ``Delta_u`` (Prop. 3).
- :func:`entry_time`: the time after which the state is in the tube (eq. 37).
- :func:`singular_points`: the points with more than one closest point (not in U, Def.
  2; the green sets of Fig. 4).
- :func:`approachability`: ``K(x_P)`` of eq. (49), the threshold of eq. (52) and whether
  a field's ``G`` makes a singular point unapproachable (Prop. 4).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._validate import as_finite_array, as_int, as_nonnegative, as_points, as_positive, as_time
from .curves.base import Curve
from .errors import AssumptionError
from .field import VectorField, _continuum_samples
from .gains import ArctanGain, as_gain
from .projection import project

__all__ = [
    "local_speed",
    "ultimate_bound",
    "entry_time",
    "singular_points",
    "singular_constant",
    "unapproachability_threshold",
    "approachability",
    "Approachability",
]


def local_speed(curve: Curve, times, samples: int | None = None) -> float:
    """``v_m``, the largest local speed ``|Pi_T dD/dt|`` of the curve (Assumption 3, eq. 8).

    ``Psi_T(x, t)`` depends on ``x`` only through ``s*(x, t)``, and every point of the
    curve is its own closest point, so the maximum over ``x`` is the maximum over the
    curve of its velocity normal to itself: ``max_s |(I - T T^T) dr/dt (s, t)|``.

    Parameters
    ----------
    curve : Curve
    times : float or array_like
        The times at which the curve is examined (the max is over these and over ``s``).
    samples : int, optional
        Number of points along the curve (default: its coarse samples).

    Returns
    -------
    float
        ``v_m`` in the curve's length per time unit; 0 for static curves.

    Examples
    --------
    >>> from curvefield.curves import deforming_saddle
    >>> v_m = local_speed(deforming_saddle(), np.linspace(0, 192, 97))
    >>> round(v_m, 3)
    0.151
    """
    if not isinstance(curve, Curve):
        raise TypeError(f"curve must be a Curve, got {type(curve).__name__}")
    ts = as_finite_array(times, "times").reshape(-1)
    if ts.size == 0:
        raise ValueError("times must hold at least one time")
    if samples is not None:
        samples = as_int(samples, "samples", minimum=2)
    if curve.is_static:
        return 0.0
    probe = VectorField(curve, v_r=1.0, gain=ArctanGain(1.0), normalized=False)
    best = 0.0
    for t in map(float, ts):  # one vectorized evaluation per time
        if samples is None:
            s = curve._coarse(t)[0]
        else:
            s0, s1 = curve.s_range
            s = np.linspace(s0, s1, samples, endpoint=not curve.closed)
        if curve.has_time_parametrization:
            # Directly (I - T T^T) dr/dt at the samples: the same as Psi_T at these points.
            _, d = curve._r_ds(s, t)
            T = d / np.linalg.norm(d, axis=-1, keepdims=True)
            v = curve._r_dt(s, t)
            ff = v - T * np.einsum("ij,ij->i", T, v)[:, None]
        else:
            ff = probe.evaluate(curve._r(s, t), t).feedforward
        best = max(best, float(np.max(np.linalg.norm(ff, axis=-1))))
    return best


def _speeds(v_r, v_m):
    v_r = as_positive(v_r, "v_r")
    v_m = as_nonnegative(v_m, "v_m")
    if not v_m < v_r:
        raise AssumptionError(
            f"v_m = {v_m} must be smaller than v_r = {v_r} (Assumption 3, eq. 8): "
            "the curve moves faster than the robot"
        )
    return v_r, v_m


def ultimate_bound(gain, v_r: float, v_m: float, delta_u: float) -> float:
    """Radius of the invariant tube ``I(t)``: ``G^-1(Delta_u / (v_r - v_m))`` (eq. 32).

    For ``G = (2/pi) atan(kf D)`` this is ``tan(pi/2 Delta_u/(v_r - v_m)) / kf`` (eq. 53).

    Parameters
    ----------
    gain : Gain or callable
        The field's G-type function.
    v_r : float
        The field's norm.
    v_m : float
        The curve's local speed (:func:`local_speed`).
    delta_u : float
        Bound on the disturbance norm, ``|delta_u| < Delta_u``.

    Raises
    ------
    AssumptionError
        If ``v_m >= v_r`` (Assumption 3) or ``delta_u >= v_r - v_m`` (Assumption 5).

    Examples
    --------
    The figure-eight flight of Sec. VI-C1 (``kf = 2``, ``v_r = 1.2``, ``Delta_u = 0.81``):

    >>> round(ultimate_bound(ArctanGain(2.0), v_r=1.2, v_m=0.0, delta_u=0.81), 2)
    0.89
    """
    g = as_gain(gain)
    v_r, v_m = _speeds(v_r, v_m)
    du = as_nonnegative(delta_u, "delta_u")
    if not du < v_r - v_m:
        raise AssumptionError(
            f"delta_u = {du} must be smaller than v_r - v_m = {v_r - v_m} (Assumption 5): "
            "the disturbance can cancel the field and no tube is guaranteed"
        )
    return float(g.inverse(du / (v_r - v_m)))


def entry_time(D0: float, t0: float, delta_u: float, max_disturbance: float) -> float:
    """Time after which the state is in the tube: ``t0 + D0 / (Delta_u - max|delta_u|)`` (eq. 37).

    Parameters
    ----------
    D0 : float
        Distance to the curve at ``t0``.
    t0 : float
        Initial time.
    delta_u : float
        The bound ``Delta_u`` used for the tube (eq. 32).
    max_disturbance : float
        The disturbance's actual maximum norm ``max|delta_u|``, ``< delta_u``.

    Examples
    --------
    >>> entry_time(D0=10.0, t0=0.0, delta_u=0.8, max_disturbance=0.3)
    20.0
    """
    D0 = as_nonnegative(D0, "D0")
    t0 = as_time(t0, "t0")
    du = as_positive(delta_u, "delta_u")
    m = as_nonnegative(max_disturbance, "max_disturbance")
    if not m < du:
        raise ValueError(
            f"max_disturbance = {m} must be smaller than delta_u = {du}: eq. (37) needs a margin"
        )
    return t0 + D0 / (du - m)


def _grid_resolution(P: np.ndarray) -> float:
    """Median distance from each point to its nearest other point."""
    from scipy.spatial import cKDTree  # deferred: keeps `import curvefield` fast

    if P.shape[0] < 2:
        raise ValueError("points must hold at least 2 points to infer a resolution; pass tolerance")
    d, _ = cKDTree(P).query(P, k=2)
    res = float(np.median(d[:, 1]))
    if not res > 0.0:
        raise ValueError("points has repeated entries only; pass tolerance")
    return res


def singular_points(curve: Curve, points, t: float = 0.0, tolerance: float | None = None) -> np.ndarray:
    """Mask of the points that have more than one closest point on the curve (not in U).

    A point is flagged when two separate parts of the curve are within ``tolerance`` of
    its distance, or when the whole of a closed curve is (the centre of a circle). Since
    ``D`` is 1-Lipschitz, the flagged points are those within about ``tolerance / 2`` of
    the singular set: on a grid of spacing ``h`` the default ``tolerance = sqrt(n) h``
    catches an isolated singular point wherever it falls in a cell.

    Parameters
    ----------
    curve : Curve
    points : array_like, shape (..., n)
    t : float
    tolerance : float, optional
        In length units. Default: ``sqrt(n)`` times the median nearest-neighbour
        spacing of ``points`` (the grid's resolution).

    Returns
    -------
    ndarray of bool, shape points.shape[:-1]

    Examples
    --------
    >>> from curvefield.curves import circle
    >>> g = np.stack(np.meshgrid(np.linspace(-1, 1, 5), np.linspace(-1, 1, 5)), axis=-1)
    >>> np.argwhere(singular_points(circle(2.0), g)).tolist()
    [[2, 2]]
    """
    if not isinstance(curve, Curve):
        raise TypeError(f"curve must be a Curve, got {type(curve).__name__}")
    P = as_points(points, curve.dim, "points")
    t = as_time(t)
    flat = P.reshape(-1, curve.dim)
    if tolerance is None:
        tol = np.sqrt(curve.dim) * _grid_resolution(flat)
    else:
        tol = as_positive(tolerance, "tolerance")
    res = project(curve, flat, t, tie_tolerance=0.0, K=8, tie_atol=tol)
    return res["ambiguous"].reshape(P.shape[:-1])


def _closest_set(curve: Curve, x_P: np.ndarray, t: float, tolerance: float):
    """The closest points ``x*(x_P)`` and their unit tangents, ``(k, n)`` each."""
    res = project(curve, x_P[None], t, tie_tolerance=tolerance, K=16)
    if not res["ambiguous"][0]:
        raise ValueError(
            f"x_P = {x_P.tolist()} has a single closest point (it is in U): Sec. V applies to "
            "singular points only; see singular_points"
        )
    D = float(res["distance"][0])
    if res["continuum"][0]:  # an arc of closest points: represented by its coarse samples
        s = _continuum_samples(curve, x_P[None], t, res["distance"], tolerance)[1]
    else:
        s = res["candidates_s"][0][res["tied"][0]]
    _, d1 = curve._r_ds(s, t)
    y = x_P - curve.difference(x_P[None], curve._r(s, t))
    return y, d1 / np.linalg.norm(d1, axis=-1, keepdims=True), D


def singular_constant(curve: Curve, x_P, t: float = 0.0, tolerance: float = 1e-8) -> float:
    """``K(x_P) = max_y min_{z != y} 2 D |(z - y)^T T*(y)| / |z - y|^2`` (eqs. 42, 49).

    The max and min run over the closest points ``x*(x_P)`` of the singular point
    ``x_P``; a continuum of them (the centre of a circle) is represented by the curve's
    coarse samples.

    Raises
    ------
    ValueError
        If ``x_P`` is not a singular point (within ``tolerance``, relative).
    """
    if not isinstance(curve, Curve):
        raise TypeError(f"curve must be a Curve, got {type(curve).__name__}")
    x = as_points(x_P, curve.dim, "x_P")
    if x.ndim != 1:
        raise ValueError(f"x_P must be one point of shape ({curve.dim},), got shape {x.shape}")
    y, T, D = _closest_set(curve, x, as_time(t), as_nonnegative(tolerance, "tolerance"))
    diff = curve.difference(y[None, :, :], y[:, None, :])  # diff[i, j] = y_j - y_i
    num = 2.0 * D * np.abs(np.einsum("ijk,ik->ij", diff, T))
    den = np.einsum("ijk,ijk->ij", diff, diff)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(den > 0.0, num / den, np.inf)
    np.fill_diagonal(ratio, np.inf)  # z = y is excluded (Lemma 10)
    gamma = np.min(ratio, axis=1)
    return float(np.max(gamma))


def unapproachability_threshold(K: float) -> float:
    """``K / sqrt(K^2 + 1)``: ``G(D(x_P))`` above it makes ``x_P`` unapproachable (eq. 52)."""
    K = as_nonnegative(K, "K")
    return float(K / np.hypot(K, 1.0))


@dataclass(frozen=True)
class Approachability:
    """Prop. 4 at a singular point ``x_P`` of a time-invariant field.

    Attributes
    ----------
    K : float
        ``K(x_P)`` of eq. (49).
    threshold : float
        ``K / sqrt(K^2 + 1)`` (eq. 52).
    G : float
        The field's ``G(D(x_P))``.
    distance : float
        ``D(x_P)``.
    unapproachable : bool
        ``G > threshold``: no trajectory of the field reaches ``x_P`` (Prop. 4). False
        means only that this sufficient condition does not hold.
    """

    K: float
    threshold: float
    G: float
    distance: float
    unapproachable: bool


def approachability(field: VectorField, x_P, t: float = 0.0) -> Approachability:
    """Check Prop. 4 (eq. 50) for the field's ``G`` at the singular point ``x_P``.

    Sec. V covers time-invariant fields; for a moving curve this analyses the curve
    frozen at ``t``.

    Examples
    --------
    >>> from curvefield import VectorField, ArctanGain
    >>> from curvefield.curves import circle
    >>> a = approachability(VectorField(circle(2.0), 1.0, ArctanGain(1.0)), [0.0, 0.0])
    >>> round(a.K, 12), a.unapproachable
    (0.0, True)
    """
    if not isinstance(field, VectorField):
        raise TypeError(f"field must be a VectorField, got {type(field).__name__}")
    K = singular_constant(field.curve, x_P, t, tolerance=max(field.tie_tolerance, 1e-8))
    x = as_points(x_P, field.curve.dim, "x_P")
    D = float(project(field.curve, x[None], as_time(t))["distance"][0])
    G = float(field.gain.G(D))
    thr = unapproachability_threshold(K)
    return Approachability(K=K, threshold=thr, G=G, distance=D, unapproachable=bool(G > thr))
