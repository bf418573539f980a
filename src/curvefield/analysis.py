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

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from ._validate import as_finite_array, as_int, as_nonnegative, as_points, as_positive, as_time
from .curves.base import Curve
from .errors import AssumptionError
from .field import VectorField, _continuum_samples
from .gains import ArctanGain, GainLike, as_gain
from .projection import project

if TYPE_CHECKING:
    import dask.array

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


def local_speed(curve: Curve, times: ArrayLike, samples: int | None = None, *,
                end_fade: float | None = None) -> float:
    """``v_m``, the largest local speed ``|Pi_T dD/dt|`` of the curve (Assumption 3, eq. 8).

    ``Psi_T(x, t)`` depends on ``x`` only through ``s*(x, t)``, and every point of the
    curve is its own closest point, so the maximum over ``x`` is the maximum over the
    curve of its velocity normal to itself: ``max_s |(I - T T^T) dr/dt (s, t)|``.

    An open curve's endpoints count with their whole velocity: where ``s*`` is pinned at
    an end it cannot follow the end's motion along the tangent, so ``Psi_T = dr/dt``
    there (``-dD/dt`` with ``s*`` fixed), and within ``end_fade`` of an end the field's
    ``Psi_T`` keeps part of the tangential component (:class:`~curvefield.VectorField`).
    A bounded segment sliding along itself has ``v_m`` equal to its speed.

    Parameters
    ----------
    curve : Curve
    times : float or array_like
        The times at which the curve is examined (the max is over these and over ``s``).
    samples : int, optional
        Number of points along the curve (default: its coarse samples); an open curve's
        samples include both endpoints.
    end_fade : float or None
        The field's ``end_fade`` (open curves): ``|Psi_T|`` is taken as that field
        computes it near the ends.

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
    probe = VectorField(curve, v_r=1.0, gain=ArctanGain(1.0), normalized=False, end_fade=end_fade)
    best = 0.0
    for t in map(float, ts):  # one vectorized evaluation per time
        if samples is None:
            s = curve._coarse(t)[0]
        else:
            s0, s1 = curve.s_range
            s = np.linspace(s0, s1, samples, endpoint=not curve.closed)
        speeds = _normal_speeds(curve, probe, s, t)
        best = max(best, float(np.max(speeds)))
        if curve.has_time_parametrization:
            # The largest value between samples: the vertex of the parabola through each
            # discrete local maximum and its neighbours, evaluated (never above the true
            # max; the sampled max alone is low by ~(spacing)^2, 5e-6 for 1024 samples).
            vertices = _parabola_vertices(curve, s, speeds)
            if vertices.size:
                best = max(best, float(np.max(_normal_speeds(curve, probe, vertices, t))))
    return best


def _normal_speeds(curve: Curve, probe: VectorField, s: np.ndarray, t: float) -> np.ndarray:
    """``|Psi_T|`` at the curve's points ``r(s, t)`` (each its own closest point)."""
    if curve.has_time_parametrization:
        # Directly v - beta (T . v) T at the samples: Psi_T at these points ((I - T T^T)
        # dr/dt, eq. 21, away from the ends of an open curve).
        _, d = curve._r_ds(s, t)
        T = d / np.linalg.norm(d, axis=-1, keepdims=True)
        v = curve._r_dt(s, t)
        beta = probe._end_weights(s, t)[1]
        ff = v - T * (beta * np.einsum("ij,ij->i", T, v))[:, None]
    else:
        ff = probe.evaluate(curve._r(s, t), t).feedforward
    return np.linalg.norm(ff, axis=-1)


def _parabola_vertices(curve: Curve, s: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Where the parabola through each discrete local maximum of ``f(s)`` and its two
    neighbours peaks (inside the samples' bracket); closed curves wrap."""
    if curve.closed:
        left, right = np.roll(f, 1), np.roll(f, -1)
        sl = np.roll(s, 1)
        sl[0] -= curve.length_s
        sr = np.roll(s, -1)
        sr[-1] += curve.length_s
        k = np.flatnonzero((f >= left) & (f >= right) & ((f > left) | (f > right)))
        a, b, c, fa, fb, fc = sl[k], s[k], sr[k], left[k], f[k], right[k]
    else:
        k = 1 + np.flatnonzero((f[1:-1] >= f[:-2]) & (f[1:-1] >= f[2:]) & ((f[1:-1] > f[:-2]) | (f[1:-1] > f[2:])))
        a, b, c, fa, fb, fc = s[k - 1], s[k], s[k + 1], f[k - 1], f[k], f[k + 1]
    num = (b - a) ** 2 * (fb - fc) - (b - c) ** 2 * (fb - fa)
    den = (b - a) * (fb - fc) - (b - c) * (fb - fa)
    ok = den != 0.0
    vertex = b[ok] - 0.5 * num[ok] / den[ok]
    vertex = np.clip(vertex, a[ok], c[ok])
    return curve.wrap_s(vertex)


def _speeds(v_r: float, v_m: float) -> tuple[float, float]:
    v_r = as_positive(v_r, "v_r")
    v_m = as_nonnegative(v_m, "v_m")
    if not v_m < v_r:
        raise AssumptionError(
            f"v_m = {v_m} must be smaller than v_r = {v_r} (Assumption 3, eq. 8): "
            "the curve moves faster than the robot"
        )
    return v_r, v_m


def ultimate_bound(gain: GainLike, v_r: float, v_m: float, delta_u: float) -> float:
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
        If ``v_m >= v_r`` (Assumption 3) or ``delta_u >= v_r - v_m`` (Assumption 5), or
        if ``G`` never reaches ``delta_u / (v_r - v_m)`` (a G-type gain may stay below 1,
        e.g. ``0.5 tanh(D)``: then no distance balances the disturbance, and there is no
        tube).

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
    y = du / (v_r - v_m)
    try:
        return float(g.inverse(y))
    except ValueError as exc:  # y at or above sup G: eq. (32) has no solution
        raise AssumptionError(
            f"delta_u / (v_r - v_m) = {y:.6g} is not reached by the gain's G (its values stay below it): "
            f"no distance where the convergence term outweighs the disturbance, so no tube (eq. 32); {exc}"
        ) from exc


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


def singular_points(curve: Curve, points: ArrayLike, t: float = 0.0, tolerance: float | None = None) -> np.ndarray:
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


def _closest_set(curve: Curve, x_P: np.ndarray, t: float, tolerance: float) -> tuple[np.ndarray, np.ndarray, float]:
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
        y = x_P - curve.difference(x_P[None], curve._r(s, t))
    else:  # each on its replica (on a torus two may share s, eq. 62)
        s = res["candidates_s"][0][res["tied"][0]]
        y = x_P - res["candidates_distance_vector"][0][res["tied"][0]]
    _, d1 = curve._r_ds(s, t)
    return y, d1 / np.linalg.norm(d1, axis=-1, keepdims=True), D


def singular_constant(curve: Curve, x_P: ArrayLike, t: float = 0.0, tolerance: float = 1e-8) -> float:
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
    # diff[i, j] = y_j - y_i in R^n: the points are on their replicas (Appendix), which
    # are as far apart as the replicated curve C_rep has them
    diff = y[None, :, :] - y[:, None, :]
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


def approachability(field: VectorField, x_P: ArrayLike, t: float = 0.0) -> Approachability:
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
    t = field.curve_time(t)
    K = singular_constant(field.curve, x_P, t, tolerance=max(field.tie_tolerance, 1e-8))
    x = as_points(x_P, field.curve.dim, "x_P")
    D = float(project(field.curve, x[None], t)["distance"][0])
    G = float(field.gain.G(D))
    thr = unapproachability_threshold(K)
    return Approachability(K=K, threshold=thr, G=G, distance=D, unapproachable=bool(G > thr))


# ---------------------------------------------------------------------------------------
# Chunked evaluation on regular grids: dask arrays, one block at a time.
# ---------------------------------------------------------------------------------------

# Points of one block by default: the field's temporaries on a block stay near 100 MB.
GRID_BLOCK_POINTS = 1 << 18
_COMPONENT_INDEX = "Z"  # the index letter of the vector components in blockwise


def _dask_array():
    try:
        import dask.array as da
    except ImportError:
        raise ImportError("chunked grid evaluation needs dask: pip install curvefield[dask]") from None
    return da


def _grid_axes(axes: Iterable[ArrayLike], n: int | None) -> list[np.ndarray]:
    """The axes of a regular grid: ``n`` finite, strictly increasing 1-D arrays."""
    if isinstance(axes, np.ndarray) and axes.ndim != 2:
        raise ValueError(f"axes must be a sequence of 1-D arrays, one per coordinate, got an array of shape "
                         f"{axes.shape}")
    try:
        items = list(axes)
    except TypeError:
        raise TypeError(f"axes must be a sequence of 1-D arrays, one per coordinate, got {type(axes).__name__}") \
            from None
    if n is not None and len(items) != n:
        raise ValueError(f"axes must hold one axis per coordinate of the curve ({n}), got {len(items)}")
    if not 1 <= len(items) <= 25:
        raise ValueError(f"axes must hold between 1 and 25 axes, got {len(items)}")
    out = []
    for k, a in enumerate(items):
        a = as_finite_array(a, f"axes[{k}]")
        if a.ndim != 1 or a.size == 0:
            raise ValueError(f"axes[{k}] must be a non-empty 1-D array, got shape {a.shape}")
        if a.size > 1 and not np.all(np.diff(a) > 0.0):
            raise ValueError(f"axes[{k}] must be strictly increasing")
        out.append(a)
    return out


def _grid_chunks(chunks: int | Iterable[int] | None, sizes: Sequence[int]) -> tuple[int, ...]:
    d = len(sizes)
    if chunks is None:
        per = max(1, int(round(GRID_BLOCK_POINTS ** (1.0 / d))))
        return tuple(min(per, m) for m in sizes)
    if isinstance(chunks, (bool, np.bool_)):
        raise TypeError(f"chunks must be None, an integer or one integer per axis, got {type(chunks).__name__}")
    if isinstance(chunks, (int, np.integer)):
        c = as_int(chunks, "chunks", minimum=1)
        return tuple(min(c, m) for m in sizes)
    try:
        items = list(chunks)
    except TypeError:
        raise TypeError(f"chunks must be None, an integer or one integer per axis, got {type(chunks).__name__}") \
            from None
    if len(items) != d:
        raise ValueError(f"chunks must hold one block length per axis ({d}), got {len(items)}")
    return tuple(min(as_int(c, f"chunks[{k}]", minimum=1), m) for k, (c, m) in enumerate(zip(items, sizes)))


def _grid_points(axs: Sequence[np.ndarray]) -> np.ndarray:
    """The points of the grid of ``axs``, ``(*lengths, n)``, in ``meshgrid(..., indexing='ij')`` order."""
    return np.stack(np.meshgrid(*axs, indexing="ij"), axis=-1)


def grid_resolution(axes: Iterable[ArrayLike]) -> float:
    """The median distance from each point of the regular grid of ``axes`` to its nearest other point.

    The same number :func:`singular_points` infers from the grid's points (its default
    tolerance is ``sqrt(n)`` times it), computed from the axes alone: a point's nearest
    neighbour is along an axis, at the smallest of its adjacent gaps, and the
    distribution of that minimum over the grid is a product over the axes, so its median
    follows from counts without building the grid.

    Examples
    --------
    >>> grid_resolution([[0.0, 0.5, 1.0, 2.0], [0.0, 2.0, 3.0]])
    0.5
    """
    import math

    axs = _grid_axes(axes, None)
    gaps = []
    for a in axs:
        d = np.diff(a)
        if d.size == 0:
            gaps.append(np.full(1, np.inf))
        else:
            gaps.append(np.minimum(np.concatenate(([np.inf], d)), np.concatenate((d, [np.inf]))))
    total = math.prod(g.size for g in gaps)
    if total < 2:
        raise ValueError("axes must give a grid of at least 2 points to infer a resolution; pass tolerance")
    ordered = [np.sort(g) for g in gaps]
    values = np.unique(np.concatenate(ordered))
    values = values[np.isfinite(values)]

    def kth(k):  # the k-th smallest (0-based) nearest-neighbour distance over the grid
        for v in values:  # capped: at most sum of the axes' lengths values
            above = math.prod(int(g.size - np.searchsorted(g, v, side="right")) for g in ordered)
            if total - above >= k + 1:
                return float(v)
        raise AssertionError("unreachable: the largest finite gap bounds every point's distance")

    if total % 2:
        return kth(total // 2)
    return float((kth(total // 2 - 1) + kth(total // 2)) / 2.0)


def _resolve(obj, kind, name):
    """``obj`` itself, or what the zero-argument factory ``obj`` builds (checked)."""
    built = obj if isinstance(obj, kind) else obj()
    if not isinstance(built, kind):
        raise TypeError(f"{name} must be a {kind.__name__} or a callable returning one, got {type(built).__name__}")
    return built


def _field_block(field, t, *axs):
    return _resolve(field, VectorField, "field")(_grid_points(axs), t)


def _singular_block(curve, t, tolerance, *axs):
    return singular_points(_resolve(curve, Curve, "curve"), _grid_points(axs), t, tolerance=tolerance)


def _blockwise(func, leading, axs, chunks, dtype, extra_axis):
    import uuid  # deferred, with dask: only the chunked functions need them
    import warnings

    da = _dask_array()
    letters = "abcdefghijklmnopqrstuvwxy"[: len(axs)]
    pairs = []
    for a, c, letter in zip(axs, chunks, letters):
        pairs += [da.from_array(a, chunks=(c,)), letter]
    out_index = letters + (_COMPONENT_INDEX if extra_axis else "")
    new_axes = {_COMPONENT_INDEX: extra_axis} if extra_axis else None
    meta = np.empty((0,) * len(out_index), dtype=dtype)
    args = [x for v in leading for x in (v, None)]
    # A fresh name per call: the graph holds objects (a field, a curve) that dask cannot hash.
    name = f"{func.__name__.strip('_')}-{uuid.uuid4().hex}"
    with warnings.catch_warnings():  # the outer product of the axes' blocks is the point
        warnings.simplefilter("ignore", da.PerformanceWarning)
        return da.blockwise(func, out_index, *args, *pairs, new_axes=new_axes, dtype=dtype, meta=meta, name=name,
                            concatenate=True)


def field_on_grid(field: VectorField | Callable[[], VectorField], axes: Iterable[ArrayLike], t: float = 0.0, *,
                  chunks: int | Iterable[int] | None = None) -> dask.array.Array:
    """The field ``Psi`` on the regular grid of ``axes``, as a dask array evaluated block by block.

    Element ``[i, j, ..., :]`` is ``Psi(x, t)`` (eq. 25) at ``x = (axes[0][i], axes[1][j], ...)``,
    the order of ``np.meshgrid(*axes, indexing='ij')``. The grid is never built whole:
    each block builds its own points, so a grid far larger than memory can be reduced
    (``.sum()``, ``.max()``), stored (``.to_zarr``) or sliced.

    Parameters
    ----------
    field : VectorField or callable
        The field, or a zero-argument callable that builds it in each block. A field
        holds closures and locks that do not pickle: with dask's threaded (default) or
        synchronous scheduler pass the field; on a ``distributed`` cluster pass a
        picklable factory (a module-level function, or a ``functools.partial`` of one).
        Note that a live ``distributed.Client`` becomes dask's default scheduler: then
        ``.compute(scheduler="threads")`` keeps a plain field in this process.
    axes : sequence of n 1-D arrays
        The grid's coordinates along each axis, finite and strictly increasing.
    t : float
    chunks : int or sequence of int, optional
        Points per block along each axis (default: about ``2**18`` points per block).

    Returns
    -------
    dask.array.Array, shape (len(axes[0]), ..., len(axes[n-1]), n), float64

    Raises
    ------
    ImportError
        Without dask (``pip install curvefield[dask]``).

    Examples
    --------
    >>> from curvefield import VectorField, ArctanGain
    >>> from curvefield.curves import circle
    >>> f = VectorField(circle(1.0), v_r=2.0, gain=ArctanGain(1.0))
    >>> psi = field_on_grid(f, [np.linspace(-2, 2, 9), np.linspace(-2, 2, 7)], chunks=4)
    >>> psi.shape, psi.numblocks
    ((9, 7, 2), (3, 2, 1))
    >>> float(np.linalg.norm(psi, axis=-1).max().compute().round(12))
    2.0
    """
    f = _resolve(field, VectorField, "field")  # checked here, once, in this process
    axs = _grid_axes(axes, f.curve.dim)
    t = as_time(t)
    sizes = tuple(a.size for a in axs)
    return _blockwise(_field_block, (field, t), axs, _grid_chunks(chunks, sizes), np.float64, f.curve.dim)


def singular_points_chunked(curve: Curve | Callable[[], Curve], axes: Iterable[ArrayLike], t: float = 0.0, *,
                            tolerance: float | None = None,
                            chunks: int | Iterable[int] | None = None) -> dask.array.Array:
    """:func:`singular_points` on the regular grid of ``axes``, as a dask array of bool, block by block.

    The criterion is that of :func:`singular_points` (each block calls it), and the
    default tolerance is the same, ``sqrt(n)`` times the grid's resolution
    (:func:`grid_resolution`), so the answer equals ``singular_points(curve, grid, t)``
    on the whole grid ``np.meshgrid(*axes, indexing='ij')``, point for point, without
    building it.

    Parameters
    ----------
    curve : Curve or callable
        The curve, or a zero-argument callable that builds it in each block (needed on a
        ``distributed`` cluster, see :func:`field_on_grid`).
    axes : sequence of n 1-D arrays
        Finite, strictly increasing.
    t : float
    tolerance : float, optional
        In length units (default ``sqrt(n) * grid_resolution(axes)``).
    chunks : int or sequence of int, optional
        Points per block along each axis (default: about ``2**18`` points per block).

    Returns
    -------
    dask.array.Array of bool, shape (len(axes[0]), ..., len(axes[n-1]))

    Examples
    --------
    >>> from curvefield.curves import circle
    >>> axes = [np.linspace(-1, 1, 5), np.linspace(-1, 1, 5)]
    >>> np.argwhere(singular_points_chunked(circle(2.0), axes, chunks=2).compute()).tolist()
    [[2, 2]]
    """
    c = _resolve(curve, Curve, "curve")
    axs = _grid_axes(axes, c.dim)
    t = as_time(t)
    tol = np.sqrt(c.dim) * grid_resolution(axs) if tolerance is None else as_positive(tolerance, "tolerance")
    sizes = tuple(a.size for a in axs)
    return _blockwise(_singular_block, (curve, t, float(tol)), axs, _grid_chunks(chunks, sizes), np.bool_, 0)


__all__ += ["grid_resolution", "field_on_grid", "singular_points_chunked"]
