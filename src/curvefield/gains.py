"""G-type gain functions (Def. 5) and their companions H (Def. 6), G' and G^-1.

A G-type function ``G: [0, inf) -> [0, 1]`` is Lipschitz, strictly increasing and
``G(0) = 0``. It weighs the convergence term of the field against the traversal term
``H = sqrt(1 - G^2)``. The inverse ``G^-1`` gives the radius of the invariant tube of
eq. (32); the derivative ``G'`` enters the field's jacobian.

Examples
--------
>>> import numpy as np
>>> g = ArctanGain(kf=2.0)
>>> float(g.G(0.0)), round(float(g.G(1e9)), 6)
(0.0, 1.0)
>>> bool(np.isclose(g.G(g.inverse(0.5)), 0.5))
True
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from ._validate import as_finite_array, as_positive

__all__ = ["Gain", "ArctanGain", "RationalGain", "CustomGain", "as_gain"]


class Gain(ABC):
    """Base class of G-type functions (Def. 5).

    Subclasses implement :meth:`G`, :meth:`dG` and :meth:`inverse`; :meth:`H` follows
    from Def. 6. All methods are vectorized: an array of distances ``D`` (any shape,
    ``D >= 0``) gives an array of the same shape.
    """

    @abstractmethod
    def G(self, D: ArrayLike) -> np.ndarray:
        """The gain ``G(D)`` in ``[0, 1]``."""

    @abstractmethod
    def dG(self, D: ArrayLike) -> np.ndarray:
        """The derivative ``dG/dD`` (used by :meth:`VectorField.jacobian`)."""

    @abstractmethod
    def inverse(self, y: ArrayLike) -> np.ndarray:
        """``G^-1(y)`` for ``0 <= y < sup G``; raises ValueError outside that range."""

    def H(self, D: ArrayLike) -> np.ndarray:
        """``H(D) = sqrt(1 - G(D)^2)`` (Def. 6), computed as ``sqrt((1-G)(1+G))``."""
        g = np.asarray(self.G(D), dtype=np.float64)
        return np.sqrt(np.clip((1.0 - g) * (1.0 + g), 0.0, 1.0))

    def dH(self, D: ArrayLike) -> np.ndarray:
        """``dH/dD = -G G' / H`` (zero where ``H = 0``)."""
        g = np.asarray(self.G(D), dtype=np.float64)
        h = self.H(D)
        dg = np.asarray(self.dG(D), dtype=np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            out = np.where(h > 0.0, -g * dg / np.where(h > 0.0, h, 1.0), 0.0)
        return out

    def _check_inverse_argument(self, y: ArrayLike) -> np.ndarray:
        a = as_finite_array(y, "y")
        if np.any(a < 0.0) or np.any(a >= 1.0):
            raise ValueError(f"y must lie in [0, 1) for the inverse of a G-type gain, got {a}")
        return a


@dataclass(frozen=True)
class ArctanGain(Gain):
    """``G(D) = (2/pi) atan(kf D)`` (Sec. III, used in all the paper's experiments).

    Parameters
    ----------
    kf : float
        Convergence gain in 1/length units, ``kf > 0``.

    Its inverse gives the tube radius of eq. (53): ``G^-1(y) = tan(pi y / 2) / kf``.
    """

    kf: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "kf", as_positive(self.kf, "kf"))

    def G(self, D: ArrayLike) -> np.ndarray:
        return (2.0 / np.pi) * np.arctan(self.kf * np.asarray(D, dtype=np.float64))

    def H(self, D: ArrayLike) -> np.ndarray:
        # 1 - G = (2/pi) atan(1/(kf D)) keeps H accurate when G is close to 1.
        kd = self.kf * np.asarray(D, dtype=np.float64)
        g = (2.0 / np.pi) * np.arctan(kd)
        with np.errstate(divide="ignore"):
            one_minus_g = (2.0 / np.pi) * np.arctan2(1.0, kd)
        return np.sqrt(one_minus_g * (1.0 + g))

    def dG(self, D: ArrayLike) -> np.ndarray:
        kd = self.kf * np.asarray(D, dtype=np.float64)
        return (2.0 / np.pi) * self.kf / (1.0 + kd * kd)

    def inverse(self, y: ArrayLike) -> np.ndarray:
        a = self._check_inverse_argument(y)
        return np.tan(0.5 * np.pi * a) / self.kf


@dataclass(frozen=True)
class RationalGain(Gain):
    """``G(D) = D / sqrt(D^2 + kf^2)`` (Sec. III), with ``H = kf / sqrt(D^2 + kf^2)``.

    Parameters
    ----------
    kf : float
        Length scale of the transition, ``kf > 0`` (same units as the positions).
    """

    kf: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "kf", as_positive(self.kf, "kf"))

    def G(self, D: ArrayLike) -> np.ndarray:
        d = np.asarray(D, dtype=np.float64)
        return d / np.hypot(d, self.kf)

    def H(self, D: ArrayLike) -> np.ndarray:
        d = np.asarray(D, dtype=np.float64)
        return self.kf / np.hypot(d, self.kf)

    def dG(self, D: ArrayLike) -> np.ndarray:
        d = np.asarray(D, dtype=np.float64)
        return self.kf**2 / np.hypot(d, self.kf) ** 3

    def inverse(self, y: ArrayLike) -> np.ndarray:
        a = self._check_inverse_argument(y)
        return a * self.kf / np.sqrt((1.0 - a) * (1.0 + a))


# Distances at which a user's G is checked for the G-type properties: from far below to
# far above any robot's scale, geometric so that both the slope at 0 and the tail count.
_CHECK_GRID = np.concatenate(([0.0], np.geomspace(1e-6, 1e6, 241)))
# Where G stops changing on the grid (rounded to its limit), the value before must already
# be this close to it (relative): the float saturation of an increasing function, not a
# plateau (which breaks "strictly increasing", Def. 5).
_SATURATION = 1e-9
# Lipschitz at 0: G(D) / D at D = 1e-6, 1e-7, ... while G(D) >= _RESOLVED (so that even a
# formula with cancellation, like 1 - exp(-D), keeps ~4 digits); over the last
# _DECADES decades it must not grow faster than D^-_GROWTH (sqrt(D) grows like D^-1/2).
_ZERO_PROBE = 10.0 ** -np.arange(6.0, 41.0)
_RESOLVED = 1e-12
_DECADES = 4
_GROWTH = 0.05
# Lipschitz elsewhere: every interval of the grid is halved up to _ZOOM times (towards the
# steeper half, while the change of G over the interval is at least _ZOOM_RESOLVED, far
# above rounding); a vertical tangent makes the slope keep growing, by more than
# _ZOOM_GROWTH over the last 10 halvings (a square-root cusp: 2^5).
_ZOOM = 60
_ZOOM_RESOLVED = 1e-9
_ZOOM_GROWTH = 4.0


@dataclass(frozen=True)
class CustomGain(Gain):
    """A user-supplied G-type function, checked at construction (Def. 5).

    Parameters
    ----------
    function : callable
        ``G(D)``, vectorized over numpy arrays of distances.
    inverse_function : callable, optional
        ``G^-1(y)``; if omitted, :meth:`inverse` solves ``G(D) = y`` by bisection.
    derivative : callable, optional
        ``G'(D)``; if omitted, central differences with step ``1e-6 max(D, D_half)``,
        ``D_half`` the distance where ``G`` reaches half its largest value on the check
        grid (the gain's own length scale: a steep gain needs a small step).
    name : str, optional
        Shown in ``repr``.

    Raises
    ------
    ValueError
        If ``G`` is not G-type (Def. 5: ``G: R+ -> [0, 1]``, Lipschitz, strictly
        increasing, ``G(0) = 0``) on a geometric grid of distances in ``[1e-6, 1e6]``:
        ``G(0) != 0``, a value outside ``[0, 1]``, a non-finite value, not strictly
        increasing (up to float resolution where ``G`` has saturated at its limit, which
        may be below 1: ``0.5 tanh(D)`` is G-type), or not Lipschitz: ``G(D) / D``
        growing without bound as ``D -> 0`` (``sqrt(D) / (1 + sqrt(D))``), or a slope
        that keeps growing on ever smaller intervals (a vertical tangent).

    Notes
    -----
    A numerical check of a few hundred values: it cannot prove the properties, only
    catch the usual ways to miss them (a power ``D^p``, ``p < 1``, at 0; a cusp; a
    plateau; a bump; values above 1).
    """

    function: Callable = field(repr=False)
    inverse_function: Callable | None = field(default=None, repr=False)
    derivative: Callable | None = field(default=None, repr=False)
    name: str = "custom"
    # the gain's length scale (set from the check grid): the step of the numeric G'
    _d_half: float = field(default=1.0, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not callable(self.function):
            raise TypeError(f"function must be callable, got {type(self.function).__name__}")
        try:
            g = np.asarray(self.function(_CHECK_GRID.copy()), dtype=np.float64)
        except Exception as exc:  # the user's code: report what it must accept
            raise TypeError(
                "function must be vectorized: G(D) is called with a numpy array of distances, "
                f"and calling it with one raised {type(exc).__name__}: {exc}"
            ) from exc
        if g.shape != _CHECK_GRID.shape:
            raise ValueError(
                f"function must be vectorized: G(D) for D of shape {_CHECK_GRID.shape} "
                f"returned shape {g.shape}"
            )
        if not np.all(np.isfinite(g)):
            raise ValueError("function is not a G-type gain: it returned non-finite values")
        if abs(g[0]) > 1e-12:
            raise ValueError(f"function is not a G-type gain: G(0) must be 0, got {g[0]}")
        if np.any(g < 0.0) or np.any(g > 1.0):
            raise ValueError(
                f"function is not a G-type gain: values must lie in [0, 1], got range "
                f"[{g.min()}, {g.max()}]"
            )
        _check_increasing(g)
        _check_lipschitz(self.function)
        # the gain's length scale, for the steps of the numeric derivative
        object.__setattr__(self, "_d_half", float(_CHECK_GRID[int(np.argmax(g >= 0.5 * g.max()))]))

    def G(self, D: ArrayLike) -> np.ndarray:
        d = np.asarray(D, dtype=np.float64)
        g = np.asarray(self.function(d), dtype=np.float64)
        if g.shape != d.shape or not np.all((g >= 0.0) & (g <= 1.0)):
            bad = d.ravel()[0] if g.shape != d.shape else d[~((g >= 0.0) & (g <= 1.0))].ravel()[0]
            raise ValueError(
                f"gain {self.name!r} is not G-type at D = {bad!r}: G(D) must be a value in [0, 1] "
                f"of the shape of D (Def. 5), got {g.ravel()[:3]}..."
            )
        return g

    def dG(self, D: ArrayLike) -> np.ndarray:
        d = np.asarray(D, dtype=np.float64)
        if self.derivative is not None:
            return np.asarray(self.derivative(d), dtype=np.float64).reshape(d.shape)
        h = 1e-6 * np.maximum(d, self._d_half)
        lo = np.maximum(d - h, 0.0)
        return (self.G(d + h) - self.G(lo)) / (d + h - lo)

    def inverse(self, y: ArrayLike) -> np.ndarray:
        a = self._check_inverse_argument(y)
        if self.inverse_function is not None:
            return np.asarray(self.inverse_function(a), dtype=np.float64).reshape(a.shape)
        return np.vectorize(self._scalar_inverse, otypes=[np.float64])(a)

    def _scalar_inverse(self, y: float) -> float:
        if y == 0.0:
            return 0.0
        hi = 1.0
        for _ in range(200):  # doubling cap: reaches 2^200, far beyond any distance
            if float(self.G(hi)) > y:
                break
            hi *= 2.0
        else:
            raise ValueError(f"y = {y} is not reached by G: G stays below it for all D")
        lo = 0.0
        for _ in range(200):  # bisection to float resolution
            mid = 0.5 * (lo + hi)
            if mid in (lo, hi):
                break
            if float(self.G(mid)) < y:
                lo = mid
            else:
                hi = mid
        return 0.5 * (lo + hi)


def _values(function: Callable, D: np.ndarray) -> np.ndarray:
    """``function(D)`` as floats of D's shape (checked like the grid's values)."""
    g = np.asarray(function(D.copy()), dtype=np.float64)
    if g.shape != D.shape or not np.all(np.isfinite(g)):
        raise ValueError(f"function is not a G-type gain: at D in [{D.min():.3g}, {D.max():.3g}] it returned "
                         f"{'non-finite values' if g.shape == D.shape else f'shape {g.shape}'}")
    return g


def _check_increasing(g: np.ndarray) -> None:
    """Strictly increasing on the grid (Def. 5), except where G has saturated to float
    resolution at its limit: equal values (or an ulp's dip) after a value already within
    ``_SATURATION`` of them, and nothing above them later."""
    eps = np.finfo(float).eps
    top = float(np.max(g))
    steps = np.diff(g)
    later = np.maximum.accumulate(g[::-1])[::-1]  # later[k] = max(g[k:])
    ulps = 4.0 * eps * top
    for k in np.flatnonzero(steps <= 0.0):
        level = g[k]
        start = k
        while start > 0 and g[start - 1] >= level - ulps:  # the start of the flat run
            start -= 1
        saturated = (later[k + 1] <= level + ulps and steps[k] >= -ulps and start > 0
                     and level - g[start - 1] <= _SATURATION * level)
        if not saturated:
            raise ValueError(
                "function is not a G-type gain: it must be strictly increasing (Def. 5), but "
                f"G({_CHECK_GRID[k]:.3g}) = {g[k]:.6g} >= G({_CHECK_GRID[k + 1]:.3g}) = {g[k + 1]:.6g}"
            )


def _check_lipschitz(function: Callable) -> None:
    """Lipschitz continuity (Def. 5; the comparison lemma of Prop. 2 needs it), near 0 and
    on every interval of the grid (see the constants above)."""
    D = _ZERO_PROBE
    g0 = _values(function, D)
    q = g0 / D
    resolved = np.flatnonzero(g0 >= _RESOLVED)
    if resolved.size > _DECADES:  # enough decades above the resolution to see a trend
        last = resolved[-1]
        first = last - _DECADES
        growth = np.log10(q[last] / q[first]) / _DECADES
        if growth > _GROWTH:
            raise ValueError(
                "function is not a G-type gain: it must be Lipschitz (Def. 5), but G(D) / D grows like "
                f"D^-{growth:.2g} as D -> 0 (G(D) / D = {q[first]:.3g} at D = {D[first]:.0e}, {q[last]:.3g} at "
                f"D = {D[last]:.0e}): a power D^p with p < 1 at 0, like sqrt(D), has no bounded slope"
            )
    # Every interval of the grid at once, each halved towards its steeper half.
    a, b = _CHECK_GRID[:-1].copy(), _CHECK_GRID[1:].copy()
    g = _values(function, _CHECK_GRID)
    ga, gb = g[:-1].copy(), g[1:].copy()
    history = np.full((_ZOOM, a.shape[0]), np.nan)  # slope at each halving, NaN once unresolved
    live = np.ones(a.shape[0], dtype=bool)
    for level in range(_ZOOM):
        mid = 0.5 * (a + b)
        live &= (a < mid) & (mid < b)
        if not live.any():
            break
        gm = ga.copy()
        gm[live] = _values(function, mid[live])
        left = gm - ga >= gb - gm  # the steeper half
        b = np.where(live & left, mid, b)
        gb = np.where(live & left, gm, gb)
        a = np.where(live & ~left, mid, a)
        ga = np.where(live & ~left, gm, ga)
        live &= gb - ga >= _ZOOM_RESOLVED  # resolved far above rounding
        history[level, live] = ((gb - ga) / (b - a))[live]
    for k in range(a.shape[0]):
        h = history[:, k][np.isfinite(history[:, k])]
        if h.shape[0] > 10 and h[-1] > _ZOOM_GROWTH * h[-11]:
            raise ValueError(
                "function is not a G-type gain: it must be Lipschitz (Def. 5), but its slope keeps growing "
                f"near D = {a[k]:.6g} (from {h[-11]:.3g} to {h[-1]:.3g} over the last 10 halvings of an "
                "interval around it): a vertical tangent"
            )


#: What a gain argument accepts: a :class:`Gain` or a plain vectorized ``G(D)``.
GainLike = Gain | Callable[[np.ndarray], ArrayLike]


def as_gain(gain: GainLike) -> Gain:
    """Accept a :class:`Gain` or a plain callable ``G(D)`` (wrapped in :class:`CustomGain`)."""
    if isinstance(gain, Gain):
        return gain
    if isinstance(gain, type):
        raise TypeError(
            f"gain must be a Gain instance such as ArctanGain(kf=2.0) or a callable G(D), "
            f"got the class {gain.__name__} itself"
        )
    if callable(gain):
        return CustomGain(gain)
    raise TypeError(f"gain must be a Gain or a callable G(D), got {type(gain).__name__}")
