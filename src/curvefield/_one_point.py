"""``field(x, t)`` at one point for a curve that only Python can evaluate.

A user's :class:`~curvefield.curves.ParametricCurve` (or any curve without a compiled
kernel) is evaluated by calling the user's functions, a few microseconds each. The
general numpy path spends far more than that on numpy's per-call overhead for arrays
of one row, so a control loop's call runs here instead: the same algorithm as
``project_numpy`` and ``VectorField._components`` (eqs. 12, 19-25), on Python floats,
calling the curve only for what it must (about six calls per query: ``r'`` on the
bracket, ``r, r', r''`` per Newton step, ``dr/dt`` for the feedforward).

It handles the common case only: one candidate of the coarse stage, a bracket with a
sign change of ``g``, an interior closest point, and ``c > 0`` in eq. (24). Anywhere
else (several candidates, ties, a continuum, a coordinate of ``D`` near half a torus
period, an endpoint, the bracket walk, a fast curve, a vanishing tangent, the re-solved
feedforward, a curve's error) it returns None and the general path decides, raises, or
recomputes. So its values are always the general path's (to rounding:
``tests/test_one_point.py``).
"""

from __future__ import annotations

import math
import operator

import numpy as np

from . import _compiled
from ._ends import fade_float, fade_widths
from ._validate import MAX_COORDINATE
from .errors import DegenerateCurveError
from .projection import FLAT_TOL, MAX_REFINE_ITER, REFINE_TOL, REPLICA_REACH, _coarse_geometry, coarse_stage

__all__ = ["PythonOnePoint", "python_one_point"]

_EPS = float(np.finfo(float).eps)


def _dot(u: list, v: list) -> float:
    return sum(map(operator.mul, u, v))


class PythonOnePoint:
    """``field(x, t)`` for one point ``x (n,)`` of a field whose curve has no compiled kernel.

    :meth:`__call__` returns the field vector, or None where the general path must decide.
    The field's settings are read once (setting any attribute of the field makes a new one).
    """

    __slots__ = ("curve", "gain", "n", "K", "v_r", "normalized", "sign", "tie_tolerance", "feedforward", "end_fade",
                 "_widths")

    def __init__(self, field):
        self.curve = field.curve
        self.gain = field.gain
        self.n = field.curve.dim
        self.K = int(field.max_candidates)
        self.v_r = float(field.v_r)
        self.normalized = bool(field.normalized)
        self.sign = -1.0 if field.reverse else 1.0
        self.tie_tolerance = float(field.tie_tolerance)
        self.end_fade = field.end_fade
        self._widths = None  # (final, first) zone widths in s of a static curve, once found
        # Psi_T: zero on a static curve, Pi_T dr/dt (eq. 21) on a time parametrization;
        # the re-solved dx*/dt (Sec. VI-A) is the general path's.
        curve = field.curve
        if curve.is_static:
            self.feedforward = "none"
        elif field.feedforward == "auto" and curve.has_time_parametrization:
            self.feedforward = "dr_dt"
        else:
            self.feedforward = "general"

    def __call__(self, x: np.ndarray, t: float) -> np.ndarray | None:
        if self.feedforward == "general" or not math.isfinite(t):
            return None
        xl = x.tolist()
        for v in xl:
            if not abs(v) <= MAX_COORDINATE:
                return None
        projected = self._project(x, xl, t)
        if projected is None:
            return None
        return self._field(t, *projected)

    # ----- the closest point (projection.project_numpy with one candidate) -----
    def _project(self, x, xl, t):
        curve = self.curve
        grid, pts, spacing, scale = _coarse_geometry(curve, t)
        m = grid.shape[0]
        X = x.reshape(1, self.n)
        idx, valid, _, dmax, flat = coarse_stage(curve, X, pts, 1.25 * spacing, min(self.K, m), FLAT_TOL * scale)
        if flat[0] or (valid.shape[1] > 1 and valid[0, 1]):
            return None  # a continuum of closest points, or several candidates (ties, the choice)
        k = int(idx[0, 0])
        L = curve.length_s
        if curve.closed:
            lo = float(grid[k - 1]) if k > 0 else float(grid[-1]) - L
            hi = float(grid[k + 1]) if k < m - 1 else float(grid[0]) + L
            near = (k - 1, k, (k + 1) % m)
        elif 0 < k < m - 1:
            lo, hi = float(grid[k - 1]), float(grid[k + 1])
            near = (k - 1, k, k + 1)
        else:
            return None  # an end sample: the bracket is clamped there
        sk = float(grid[k])
        # g = -D^T r' at the bracket (eq. 12): r there is the coarse samples themselves.
        D3 = self._difference(X, xl, pts[list(near)])
        d3 = curve._dr_ds(np.array([lo, sk, hi]), t).tolist()
        g_lo, g_k, g_hi = (-_dot(D, d) for D, d in zip(D3, d3))
        if g_k <= 0.0:  # the minimum lies right of the sample
            a, b, ga, gb = sk, hi, g_k, g_hi
        else:
            a, b, ga, gb = lo, sk, g_lo, g_k
        if ga >= 0.0 or gb <= 0.0:
            return None  # no sign change: the bracket walk, or an endpoint
        # projection.refine: Newton on g, safeguarded by the bracket, from the secant point.
        tol = REFINE_TOL * L
        c = a - ga * (b - a) / (gb - ga)
        if not a < c < b:
            c = 0.5 * (a + b)
        for _ in range(MAX_REFINE_ITER):
            p, d1, d2 = curve._r_ds_dss(np.array([c]), t)
            D = self._difference(X, xl, p)[0]
            r1, r2 = d1[0].tolist(), d2[0].tolist()
            g = -_dot(D, r1)
            gp = _dot(r1, r1) - _dot(D, r2)
            if g >= 0.0:
                b = c
            if g <= 0.0:
                a = c
            newton = c - g / gp if gp != 0.0 else math.nan
            ok = gp > 0.0 and a <= newton <= b
            nxt = newton if ok else 0.5 * (a + b)
            if g == 0.0:
                nxt = c
                break
            if (ok and abs(nxt - c) <= tol) or b - a <= tol:
                break
            c = nxt
        else:
            return None
        s = min(max(nxt, a), b)
        # r and r' at s from those at c: |s - c| <= tol, so the next terms (~tol^2 r'') are
        # far below rounding; this saves two more calls of the curve.
        h = s - c
        D = [Di - ri * h for Di, ri in zip(D, r1)]
        r1 = [ri + qi * h for ri, qi in zip(r1, r2)]
        s0, s1 = curve.s_range
        if curve.closed:  # Curve.wrap_s on a float: Python's % is numpy's mod
            s = s0 + (s - s0) % L
            if s >= s1:
                s = s0
        dist = math.sqrt(_dot(D, D))
        level = dist + max(self.tie_tolerance * scale + 8.0 * _EPS * dist, 0.0)
        if curve.periods is not None and self._near_half_period(D, level + REPLICA_REACH * spacing):
            return None  # another replica may be as close (eq. 62): the general path's candidates
        if curve.closed:
            if float(dmax[0]) <= level:
                return None  # the whole closed curve equally close (the centre of a circle)
        else:
            eps = 4.0 * REFINE_TOL * L
            if s - s0 <= eps or s1 - s <= eps:
                return None  # the closest point is an endpoint
        return s, D, dist, r1, scale

    def _near_half_period(self, D, reach):
        """Whether ``D`` on the other replica of some coordinate is within ``reach``
        (where ``project_numpy`` makes a candidate there, ``_add_replicas``)."""
        d2 = _dot(D, D)
        for Di, T in zip(D, self.curve.periods):
            if T is not None:
                flipped = Di - T if Di >= 0.0 else Di + T
                if d2 - Di * Di + flipped * flipped <= reach * reach:
                    return True
        return False

    def _difference(self, X, xl, points):
        """``x - points`` as lists of floats (to the nearest replica on a torus)."""
        if self.curve.periods is None:
            return [[xi - pi for xi, pi in zip(xl, row)] for row in points.tolist()]
        return self.curve.difference(X, points).tolist()

    # ----- the field (VectorField._components and _normalize) -----
    def _field(self, t, s, D, dist, r1, scale):
        curve = self.curve
        speed = math.sqrt(_dot(r1, r1))
        if speed <= 1e-12 * max(1.0, scale) / curve.length_s:
            return None  # the tangent vanishes: the general path raises
        T = [self.sign * v / speed for v in r1]
        weights = self._end_weights(s, t)
        if weights is None:
            return None
        fade_w, beta = weights
        d = np.array([dist])
        G = float(self.gain.G(d)[0])
        H0 = float(self.gain.H(d)[0])
        H = fade_w * H0
        if dist > 0.0:
            psi_S = [-G * (Di / dist) + H * Ti for Di, Ti in zip(D, T)]
        else:
            psi_S = [H * Ti for Ti in T]
        if self.feedforward == "dr_dt":
            v = curve._r_dt(np.array([s]), t)[0].tolist()
            Tv = beta * _dot(T, v)
            psi_T = [vi - Ti * Tv for vi, Ti in zip(v, T)]
        else:
            psi_T = [0.0] * self.n
        if not self.normalized:
            return np.array([self.v_r * u + w for u, w in zip(psi_S, psi_T)])
        a = _dot(psi_S, psi_S) + (1.0 - fade_w * fade_w) * H0 * H0  # field._scale_norm
        b = _dot(psi_S, psi_T)
        c = self.v_r**2 - _dot(psi_T, psi_T)
        if c <= 0.0:
            return None  # Assumption 3 fails: the general path raises or saturates
        eta = 0.0  # where Psi_S = 0 (_positive_root)
        if a > 0.0:
            root = math.sqrt(b * b + a * c)
            eta = c / (b + root) if b >= 0.0 else (root - b) / a
            if not math.isfinite(eta):
                eta = 0.0
        return np.array([eta * u + w for u, w in zip(psi_S, psi_T)])

    def _end_weights(self, s, t):
        """``(w, beta)`` of ``_ends.end_weights`` at ``s``, or None where the general path
        must decide (an end's tangent vanishes)."""
        curve = self.curve
        if curve.closed:
            return 1.0, 1.0
        s0, s1 = curve.s_range
        widths = self._widths
        if widths is None:
            try:
                widths = fade_widths(curve, t, self.end_fade, self.sign < 0.0)
            except DegenerateCurveError:
                return None  # an end's tangent vanishes: the general path raises
            if self.end_fade is None or curve.is_static:
                self._widths = widths
        final, first = (s0, s1) if self.sign < 0.0 else (s1, s0)
        w = fade_float(self.sign * (final - s) / widths[0])
        return w, w * fade_float(self.sign * (s - first) / widths[1])


def python_one_point(field, t: float) -> PythonOnePoint | None:
    """The :class:`PythonOnePoint` call of ``field``, or None when its curve has a
    compiled kernel (then :func:`curvefield._compiled.one_point` applies, or the
    general path)."""
    if _compiled.kernel_for(field.curve, t) is not None:
        return None
    return PythonOnePoint(field)
