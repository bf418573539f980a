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
        ``G'(D)``; if omitted, central differences with step ``1e-6 max(1, D)``.
    name : str, optional
        Shown in ``repr``.

    Raises
    ------
    ValueError
        If ``G`` is not G-type on a geometric grid of distances in ``[1e-6, 1e6]``:
        ``G(0) != 0``, a value outside ``[0, 1]``, a non-finite value, or not strictly
        increasing (up to float resolution where ``G`` has saturated at 1).
    """

    function: Callable = field(repr=False)
    inverse_function: Callable | None = field(default=None, repr=False)
    derivative: Callable | None = field(default=None, repr=False)
    name: str = "custom"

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
        # Strictly increasing, except where G has saturated at 1 within float resolution.
        steps = np.diff(g)
        unsaturated = g[:-1] < 1.0 - 1e-12
        if np.any(steps[unsaturated] <= 0.0):
            k = int(np.flatnonzero(unsaturated & (steps <= 0.0))[0])
            raise ValueError(
                "function is not a G-type gain: it must be strictly increasing, but "
                f"G({_CHECK_GRID[k]:.3g}) = {g[k]:.6g} >= G({_CHECK_GRID[k + 1]:.3g}) = {g[k + 1]:.6g}"
            )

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
        h = 1e-6 * np.maximum(1.0, d)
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
