"""The curve contract shared by every curve type.

A curve is ``r(s, t)`` for ``s`` in ``s_range = (s0, s1)``: closed (``s`` wraps) or open
(bounded, with two endpoints), in ``n >= 2`` dimensions, possibly on a torus
(``periods``, Appendix eqs. 58-63). Public methods validate their input and follow the
shape rule ``evaluate(s, t) -> s.shape + (n,)``; the underscored methods are the fast
internal kernels used by :mod:`curvefield.projection` and :mod:`curvefield.field`: they
take a 1-D float64 ``s`` and a float ``t`` and skip validation of the input.
"""

from __future__ import annotations

import math
import threading
from abc import ABC, abstractmethod
from collections import OrderedDict
from collections.abc import Callable, Iterable
from typing import Generic, TypeVar

import numpy as np
from numpy.typing import ArrayLike

from .._validate import as_finite_array, as_time

__all__ = ["Curve", "wrap_difference", "TimeCache", "central_times", "dyadic"]

_T = TypeVar("_T")

# Finite-difference steps, relative to the parameter range (s) or to the curve's time
# scale (t; absolute, never relative to |t|: a robot's clock reads ~1.7e9 s): cbrt(eps)
# balances truncation and rounding for first central differences (error ~1e-10 relative
# for smooth curves), eps^(1/4) for second ones (~1e-7: a second difference cannot do
# better than ~sqrt(eps) in double precision).
FD_STEP_FIRST = np.finfo(float).eps ** (1.0 / 3.0)
FD_STEP_SECOND = np.finfo(float).eps ** 0.25


def dyadic(h: float) -> float:
    """The power of two nearest ``h > 0``: a time step that ``t + h`` adds exactly.

    With a step of ``2^k`` s, ``t +- h`` are exact floats at every clock whose float
    spacing is at most ``h`` (``|t| < 2^(53 + k)``): a curve delayed by ``t0``,
    ``r0(s, t - t0)``, is then sampled at exactly ``tau +- h`` at ``t = t0 + tau``, the
    times at which ``r0`` is sampled at ``tau``.
    """
    return 2.0 ** round(math.log2(h))


def central_times(t: float, h: float) -> tuple[float, float, float]:
    """``t + h``, ``t - h`` and the step actually taken between them, ``(t + h) - (t - h)``.

    ``t +- h`` are rounded to floats: at a Unix clock (``t ~ 1.7e9`` s, floats 2.4e-7 s
    apart) a step of 1e-4 s is off by up to 0.1 %, so a central difference is divided by
    the step taken, not by ``2 h``. A step below 16 float spacings of ``t`` is raised to
    that (a finer difference cannot be taken at that clock: see ``VectorField.t_origin``).
    """
    h = max(h, 16.0 * math.ulp(t))
    plus, minus = t + h, t - h
    return plus, minus, plus - minus


def wrap_difference(diff: np.ndarray, periods: Iterable[float | None] | None) -> np.ndarray:
    """Map differences to the nearest replica on a torus (eqs. 60, 62, 63).

    Each coordinate ``i`` with a period ``T_i`` is replaced by ``diff_i - T_i k*``, the
    representative of smallest magnitude (in ``[-T_i/2, T_i/2]``); coordinates whose
    period is ``None`` are left unchanged. ``diff`` has shape ``(..., n)``.
    """
    if periods is None:
        return diff
    out = np.array(diff, dtype=np.float64, copy=True)
    for i, T in enumerate(periods):
        if T is not None:
            out[..., i] -= T * np.round(out[..., i] / T)
    return out


class TimeCache(Generic[_T]):
    """A small, thread-safe memo of what a moving curve builds at a time ``t``.

    A pure cache (values never change for a given ``t``) that holds no reference to
    its owner, so a discarded curve is freed by reference counting alone.
    """

    def __init__(self, build: Callable[[float], _T], size: int = 16) -> None:
        self._build = build
        self._size = size
        self._items: OrderedDict[float, _T] = OrderedDict()
        self._lock = threading.Lock()

    def __call__(self, t: float) -> _T:
        key = float(t)
        with self._lock:
            if key in self._items:
                self._items.move_to_end(key)
                return self._items[key]
        value = self._build(key)  # outside the lock: builds may be slow and call back
        with self._lock:
            self._items[key] = value
            while len(self._items) > self._size:
                self._items.popitem(last=False)
        return value


class Curve(ABC):
    """Base class of curves ``r(s, t)`` (Sec. II).

    Attributes
    ----------
    dim : int
        Dimension ``n`` of the space.
    s_range : tuple of float
        Parameter interval ``(s0, s1)``.
    closed : bool
        Closed curves wrap in ``s``; open curves end at ``s0`` and ``s1``.
    periods : tuple or None
        Torus periods ``(T_1, ..., T_n)`` with ``None`` for a coordinate that does not wrap.
    is_static : bool
        True when ``r`` does not depend on ``t``.
    """

    dim: int
    s_range: tuple[float, float]
    closed: bool
    periods: tuple[float | None, ...] | None
    is_static: bool

    # ----- internal kernels (s: 1-D float64, t: float; no input validation) -----
    @abstractmethod
    def _r(self, s: np.ndarray, t: float) -> np.ndarray:
        """Points ``(m, n)``."""

    @abstractmethod
    def _r_ds(self, s: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Points and ``dr/ds``, each ``(m, n)``."""

    def _dr_ds(self, s: np.ndarray, t: float) -> np.ndarray:
        """``dr/ds (m, n)`` alone (subclasses skip the points when they can)."""
        return self._r_ds(s, t)[1]

    @abstractmethod
    def _r_ds_dss(self, s: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Points, ``dr/ds`` and ``d2r/ds2``, each ``(m, n)``."""

    @abstractmethod
    def _coarse(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Coarse samples for the global stage: increasing ``s (m,)`` and points ``(m, n)``."""

    @property
    def has_time_parametrization(self) -> bool:
        """True when ``dr/dt`` at fixed ``s`` is meaningful (see :meth:`_r_dt`)."""
        return True

    def _r_dt(self, s: np.ndarray, t: float) -> np.ndarray:
        """``dr/dt`` at fixed ``s``, ``(m, n)``; zero for static curves."""
        return np.zeros((s.shape[0], self.dim))

    def _r_dst(self, s: np.ndarray, t: float) -> np.ndarray:
        """``d2r/(ds dt)``, ``(m, n)``; zero for static curves."""
        return np.zeros((s.shape[0], self.dim))

    # ----- shared helpers -----
    @property
    def length_s(self) -> float:
        """Length ``s1 - s0`` of the parameter interval."""
        return self.s_range[1] - self.s_range[0]

    def wrap_s(self, s: np.ndarray) -> np.ndarray:
        """Map parameters into ``[s0, s1)`` for closed curves; clip for open ones."""
        s0, s1 = self.s_range
        if self.closed:
            w = s0 + np.mod(s - s0, s1 - s0)
            return np.where(w >= s1, s0, w)  # mod of a tiny negative rounds up to s1
        return np.clip(s, s0, s1)

    def difference(self, x: np.ndarray, points: np.ndarray) -> np.ndarray:
        """``x - points`` taken to the nearest torus replica (eq. 63); plain on R^n."""
        return wrap_difference(x - points, self.periods)

    # ----- public, validated API -----
    def _as_s(self, s: ArrayLike) -> tuple[np.ndarray, tuple[int, ...]]:
        a = as_finite_array(s, "s")
        return a.reshape(-1), a.shape

    def evaluate(self, s: ArrayLike, t: float = 0.0) -> np.ndarray:
        """Points ``r(s, t)``: ``s`` of any shape gives ``s.shape + (n,)``."""
        flat, shape = self._as_s(s)
        t = as_time(t)
        return self._r(flat, t).reshape(shape + (self.dim,))

    def derivative(self, s: ArrayLike, t: float = 0.0) -> np.ndarray:
        """``dr/ds`` (eq. 5, not normalized): ``s.shape + (n,)``."""
        flat, shape = self._as_s(s)
        t = as_time(t)
        return self._dr_ds(flat, t).reshape(shape + (self.dim,))

    def second_derivative(self, s: ArrayLike, t: float = 0.0) -> np.ndarray:
        """``d2r/ds2``: ``s.shape + (n,)``."""
        flat, shape = self._as_s(s)
        t = as_time(t)
        return self._r_ds_dss(flat, t)[2].reshape(shape + (self.dim,))

    def time_derivative(self, s: ArrayLike, t: float = 0.0) -> np.ndarray:
        """``dr/dt`` at fixed ``s``: ``s.shape + (n,)``.

        Raises
        ------
        ValueError
            For a time-varying curve given as a sequence of points, whose parameter
            is re-made at each time: only the motion normal to the curve is defined
            there, and the field computes it by re-solving the closest point (Sec. VI-A).
        """
        if not self.has_time_parametrization:
            raise ValueError(
                "time_derivative is not defined for this curve: its parametrization is "
                "re-made at each t; the field uses the closest point at shifted times instead"
            )
        flat, shape = self._as_s(s)
        t = as_time(t)
        return self._r_dt(flat, t).reshape(shape + (self.dim,))

    def unit_tangent(self, s: ArrayLike, t: float = 0.0) -> np.ndarray:
        """The normalized tangent ``T = r' / |r'|`` (Def. 3): ``s.shape + (n,)``."""
        d = self.derivative(s, t)
        return d / np.linalg.norm(d, axis=-1, keepdims=True)
