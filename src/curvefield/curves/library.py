"""The paper's curves, with its constants as defaults, and a few simple shapes.

All analytic curves carry exact derivatives, so the field, its feedforward term and its
jacobian need no finite differences on them.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .._validate import as_finite_array, as_positive
from .letters import letter_points
from .parametric import ParametricCurve
from .sampled import SampledCurve

__all__ = ["figure_eight", "deforming_saddle", "trefoil", "circle", "ellipse", "segment", "letter"]

TWO_PI = 2.0 * np.pi


def _stack(*cols):
    return np.stack(np.broadcast_arrays(*cols), axis=-1)


def _with_spec(curve: ParametricCurve, kind: str, *params: float) -> ParametricCurve:
    """Tag a library curve with its formula's name and constants, so that a compiled
    kernel can evaluate the same formula without calling back into Python."""
    curve._kernel_spec = (kind, tuple(float(p) for p in params))  # type: ignore[attr-defined]
    return curve


def figure_eight(c1: float = 6.0, c2: float = 3.0, c3: float = 1.0, h0: float = 5.0) -> ParametricCurve:
    """The static figure-eight of eq. (54), in metres: ``[c1 cos s, c2 sin 2s, h0 + c3 sin s]``.

    It does not self-intersect: it passes over ``(0, 0)`` at heights ``h0 +- c3``.

    Examples
    --------
    >>> figure_eight().evaluate(0.0).tolist()
    [6.0, 0.0, 5.0]
    """
    c1, c2, c3 = (as_positive(v, n) for v, n in ((c1, "c1"), (c2, "c2"), (c3, "c3")))
    h0 = float(as_finite_array(h0, "h0"))
    return _with_spec(ParametricCurve(
        lambda s, t: _stack(c1 * np.cos(s), c2 * np.sin(2 * s), h0 + c3 * np.sin(s)),
        (0.0, TWO_PI),
        closed=True,
        dr_ds=lambda s, t: _stack(-c1 * np.sin(s), 2 * c2 * np.cos(2 * s), c3 * np.cos(s)),
        d2r_ds2=lambda s, t: _stack(-c1 * np.cos(s), -4 * c2 * np.sin(2 * s), -c3 * np.sin(s)),
        static=True,
    ), "figure_eight", c1, c2, c3, h0)


def deforming_saddle(c1: float = 5.0, c2: float = 5.0, c3: float = 3.5, omega1: float = 0.05,
                     omega2: float = 0.025, h0: float = 7.0) -> ParametricCurve:
    """The moving, deforming saddle of eq. (55), in metres and seconds.

    ``r(s, t) = R_z(omega1 t) [c1 cos s, c2 sin s, h0 + c3 cos(omega2 t) cos(s)^2]``.

    Examples
    --------
    >>> c = deforming_saddle()
    >>> c.is_static, c.evaluate(0.0, t=0.0).tolist()
    (False, [5.0, 0.0, 10.5])
    """
    c1, c2, c3 = (as_positive(v, n) for v, n in ((c1, "c1"), (c2, "c2"), (c3, "c3")))
    w1 = float(as_finite_array(omega1, "omega1"))
    w2 = float(as_finite_array(omega2, "omega2"))
    h0 = float(as_finite_array(h0, "h0"))

    def rotate(v, t):
        c, s = np.cos(w1 * t), np.sin(w1 * t)
        return _stack(c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1], v[..., 2])

    def rotate_rate(v, t):  # d/dt of R_z(w1 t) applied to a fixed v
        c, s = np.cos(w1 * t), np.sin(w1 * t)
        return w1 * _stack(-s * v[..., 0] - c * v[..., 1], c * v[..., 0] - s * v[..., 1], 0.0 * v[..., 2])

    def body(s, t):
        return _stack(c1 * np.cos(s), c2 * np.sin(s), h0 + c3 * np.cos(w2 * t) * np.cos(s) ** 2)

    def body_s(s, t):
        return _stack(-c1 * np.sin(s), c2 * np.cos(s), -c3 * np.cos(w2 * t) * np.sin(2 * s))

    def body_ss(s, t):
        return _stack(-c1 * np.cos(s), -c2 * np.sin(s), -2 * c3 * np.cos(w2 * t) * np.cos(2 * s))

    def body_t(s, t):
        z = -c3 * w2 * np.sin(w2 * t) * np.cos(s) ** 2
        return _stack(0.0 * s, 0.0 * s, z)

    return _with_spec(ParametricCurve(
        lambda s, t: rotate(body(s, t), t),
        (0.0, TWO_PI),
        closed=True,
        dr_ds=lambda s, t: rotate(body_s(s, t), t),
        d2r_ds2=lambda s, t: rotate(body_ss(s, t), t),
        dr_dt=lambda s, t: rotate_rate(body(s, t), t) + rotate(body_t(s, t), t),
        static=False,
    ), "deforming_saddle", c1, c2, c3, w1, w2, h0)


def trefoil() -> ParametricCurve:
    """The knot-like curve of eq. (57) flown in Sec. VI-D (Figs. 9-10), in metres.

    ``r(s) = [sin s + 2 sin 2s, cos s - 2 cos 2s, -sin 3s]``.
    """
    return _with_spec(ParametricCurve(
        lambda s, t: _stack(np.sin(s) + 2 * np.sin(2 * s), np.cos(s) - 2 * np.cos(2 * s), -np.sin(3 * s)),
        (0.0, TWO_PI),
        closed=True,
        dr_ds=lambda s, t: _stack(np.cos(s) + 4 * np.cos(2 * s), -np.sin(s) + 4 * np.sin(2 * s), -3 * np.cos(3 * s)),
        d2r_ds2=lambda s, t: _stack(-np.sin(s) - 8 * np.sin(2 * s), -np.cos(s) + 8 * np.cos(2 * s), 9 * np.sin(3 * s)),
        static=True,
    ), "trefoil")


def _centre(center: ArrayLike, name: str = "center") -> np.ndarray:
    c = as_finite_array(center, name)
    if c.ndim != 1 or c.shape[0] < 2:
        raise ValueError(f"{name} must be a point of dimension >= 2, got shape {c.shape}")
    return c


def ellipse(a: float = 2.0, b: float = 1.0, center: ArrayLike = (0.0, 0.0)) -> ParametricCurve:
    """The ellipse ``center + [a cos s, b sin s, 0, ...]``, counter-clockwise.

    Its dimension is that of ``center``; it lies in the plane of the first two axes.
    """
    a, b = as_positive(a, "a"), as_positive(b, "b")
    c = _centre(center)
    pad = [0.0] * (c.shape[0] - 2)

    def r(s, t):
        return c + _stack(a * np.cos(s), b * np.sin(s), *[0.0 * s + z for z in pad])

    return _with_spec(ParametricCurve(
        r, (0.0, TWO_PI), closed=True,
        dr_ds=lambda s, t: _stack(-a * np.sin(s), b * np.cos(s), *[0.0 * s for _ in pad]),
        d2r_ds2=lambda s, t: _stack(-a * np.cos(s), -b * np.sin(s), *[0.0 * s for _ in pad]),
        static=True,
    ), "ellipse", a, b, *c)


def circle(radius: float = 1.0, center: ArrayLike = (0.0, 0.0)) -> ParametricCurve:
    """The circle of ``radius`` about ``center`` in the plane of the first two axes.

    Examples
    --------
    >>> circle(2.0).evaluate(0.0).tolist()
    [2.0, 0.0]
    """
    r = as_positive(radius, "radius")
    return ellipse(r, r, center)


def segment(start: ArrayLike, end: ArrayLike) -> ParametricCurve:
    """The open straight segment from ``start`` to ``end`` (``s`` in [0, 1])."""
    p = _centre(start, "start")
    q = as_finite_array(end, "end")
    if q.shape != p.shape:
        raise ValueError(f"end must have the shape of start {p.shape}, got {q.shape}")
    d = q - p
    if not np.linalg.norm(d) > 0.0:
        raise ValueError("end must differ from start: a segment of zero length has no tangent")
    return _with_spec(ParametricCurve(
        lambda s, t: p + s[:, None] * d, (0.0, 1.0), closed=False,
        dr_ds=lambda s, t: np.broadcast_to(d, (s.shape[0], d.shape[0])).copy(),
        d2r_ds2=lambda s, t: np.zeros((s.shape[0], d.shape[0])),
        samples=16, static=True,
    ), "segment", *p, *q)


def letter(ch: str, points: int = 1000) -> SampledCurve:
    """A closed curve shaped like the letter ``ch`` (one of U, F, M, G), as in Fig. 4.

    The outline of a block letter about 10 units tall with rounded corners, given as
    ``points`` equally spaced points (1000 in the paper).

    Examples
    --------
    >>> letter("U").points.shape
    (1000, 2)
    """
    return SampledCurve(letter_points(ch, points), closed=True)


