"""Disturbance models ``delta_u`` for the perturbed integrator ``x' = Psi(x, t) + delta_u`` (Sec. IV).

Every model is a small frozen dataclass with the same interface:

- ``sample(t, x, sample, rng)`` returns the disturbance at the positions ``x (..., n)`` at
  time ``t``, an array of ``x``'s shape. ``sample`` is the :class:`~curvefield.field.FieldSample`
  of the field at ``(x, t)`` (leading shape ``x.shape[:-1]``): it gives the distance vector
  ``D`` and the tangent ``T*`` that state-dependent models need. ``rng`` is a
  :class:`numpy.random.Generator`; only random models use it (deterministic ones accept
  ``None``).
- ``max_norm``: the supremum of ``|delta_u|`` the model can produce, the quantity to compare
  with ``v_r - v_m`` in Assumption 5.
- ``random``: whether ``sample`` draws from ``rng``. A random model is not a function of
  ``(t, x)``, which adaptive ODE solvers require (see
  :func:`curvefield.sim.simulate_integrator`).
- ``dim``: the dimension the model is tied to, or ``None`` when it works in any ``n``.

Subclass :class:`Disturbance` to add a model.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .._validate import as_finite_array, as_nonnegative, as_positive
from ..field import FieldSample

__all__ = ["Disturbance", "NoDisturbance", "BoundedRandom", "ConstantBias", "Adversarial"]


class Disturbance(ABC):
    """Base class of disturbance models ``delta_u(t, x)`` (Sec. IV).

    Subclasses implement :meth:`sample` and :attr:`max_norm` and set :attr:`random`.
    """

    #: True when :meth:`sample` draws from its ``rng`` argument.
    random: ClassVar[bool] = False

    @property
    @abstractmethod
    def max_norm(self) -> float:
        """Supremum of ``|delta_u|`` over everything the model can produce (Assumption 5)."""

    @property
    def dim(self) -> int | None:
        """Dimension ``n`` the model is tied to, or ``None`` for any dimension."""
        return None

    @abstractmethod
    def sample(self, t: float, x: np.ndarray, sample: FieldSample, rng: np.random.Generator | None) -> np.ndarray:
        """The disturbance at positions ``x (..., n)`` and time ``t``.

        Parameters
        ----------
        t : float
            Time, seconds.
        x : ndarray, shape (..., n)
            Positions.
        sample : FieldSample
            The field at ``(x, t)``, leading shape ``x.shape[:-1]``.
        rng : numpy.random.Generator or None
            Source of randomness; ignored by deterministic models.

        Returns
        -------
        ndarray, shape (..., n)
        """


@dataclass(frozen=True)
class NoDisturbance(Disturbance):
    """``delta_u = 0``: the unperturbed integrator of Prop. 2.

    Examples
    --------
    >>> NoDisturbance().max_norm
    0.0
    """

    @property
    def max_norm(self) -> float:
        return 0.0

    def sample(self, t: float, x: np.ndarray, sample: FieldSample | None,
               rng: np.random.Generator | None) -> np.ndarray:
        return np.zeros(np.shape(x), dtype=np.float64)


@dataclass(frozen=True)
class BoundedRandom(Disturbance):
    """Uniform in the open ball ``|delta_u| < bound``, drawn anew at each call (Prop. 3).

    A direction uniform on the sphere (a normalized standard normal vector) times a
    radius ``bound * U^(1/n)`` with ``U`` uniform in ``[0, 1)``: uniform in volume, and
    ``|delta_u| < bound`` strictly, as Prop. 3 asks (``|delta_u| < Delta_u``), so
    ``Delta_u = bound`` is a valid bound. Each call draws ``x.shape[:-1]`` vectors: first
    the normal vectors, then the radii, in C order.

    Parameters
    ----------
    bound : float
        Radius of the ball, > 0, in length per time (the units of ``v_r``).

    Examples
    --------
    >>> import numpy as np
    >>> d = BoundedRandom(0.5)
    >>> v = d.sample(0.0, np.zeros((1000, 3)), None, np.random.default_rng(0))
    >>> v.shape, bool(np.all(np.linalg.norm(v, axis=-1) < 0.5))
    ((1000, 3), True)
    """

    bound: float
    random: ClassVar[bool] = True

    def __post_init__(self):
        object.__setattr__(self, "bound", as_positive(self.bound, "bound"))

    @property
    def max_norm(self) -> float:
        """``bound``: the supremum, never attained."""
        return self.bound

    def sample(self, t: float, x: np.ndarray, sample: FieldSample | None,
               rng: np.random.Generator | None) -> np.ndarray:
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy.random.Generator for BoundedRandom, got {type(rng).__name__}")
        shape = np.shape(x)
        n = shape[-1]
        z = rng.standard_normal(shape)
        u = rng.random(shape[:-1])
        norm = np.linalg.norm(z, axis=-1, keepdims=True)
        # A zero normal vector has probability zero; give it a fixed direction anyway.
        e1 = np.zeros(n)
        e1[0] = 1.0
        direction = np.where(norm > 0.0, z / np.where(norm > 0.0, norm, 1.0), e1)
        return (self.bound * u ** (1.0 / n))[..., None] * direction


@dataclass(frozen=True)
class ConstantBias(Disturbance):
    """A constant disturbance ``delta_u = vector`` (a steady wind, a calibration offset).

    Parameters
    ----------
    vector : array_like, shape (n,)
        The disturbance, finite; stored as a tuple of floats.

    Examples
    --------
    >>> ConstantBias([0.3, 0.4]).max_norm
    0.5
    """

    vector: tuple

    def __post_init__(self):
        v = as_finite_array(self.vector, "vector")
        if v.ndim != 1 or v.shape[0] < 1:
            raise ValueError(f"vector must be a 1-D array of shape (n,), got shape {v.shape}")
        object.__setattr__(self, "vector", tuple(float(c) for c in v))

    @property
    def max_norm(self) -> float:
        return float(np.linalg.norm(self.vector))

    @property
    def dim(self) -> int:
        return len(self.vector)

    def sample(self, t: float, x: np.ndarray, sample: FieldSample | None,
               rng: np.random.Generator | None) -> np.ndarray:
        shape = np.shape(x)
        if shape[-1] != len(self.vector):
            raise ValueError(
                f"x must have shape (..., {len(self.vector)}) to match the bias vector, got shape {shape}"
            )
        return np.broadcast_to(np.asarray(self.vector, dtype=np.float64), shape).copy()


@dataclass(frozen=True)
class Adversarial(Disturbance):
    """The worst case of Prop. 3: norm ``magnitude`` straight away from the curve.

    ``delta_u = magnitude * D / |D|`` with ``D = x - x*`` the distance vector (eq. 3). It
    maximizes ``dP/dt = -eta G D + D^T delta_u`` (eq. 33) over ``|delta_u| <= magnitude``,
    so on a static curve ``D' = -v_r G(D) + magnitude`` and the distance settles at
    ``G^-1(magnitude / v_r)``: the tube of eq. (32) is tight.

    On the curve (``D = 0``) the direction is undefined; the model then pushes along a
    fixed normal: the coordinate axis least aligned with the tangent ``T*``, with its
    component along ``T*`` removed and normalized. The choice is deterministic.

    Parameters
    ----------
    magnitude : float
        The disturbance's norm, >= 0, in length per time.

    Examples
    --------
    >>> from curvefield import VectorField, ArctanGain
    >>> from curvefield.curves import circle
    >>> f = VectorField(circle(1.0), v_r=1.0, gain=ArctanGain(1.0))
    >>> x = np.array([[2.0, 0.0], [1.0, 0.0]])
    >>> Adversarial(0.5).sample(0.0, x, f.evaluate(x), None).round(12).tolist()
    [[0.5, 0.0], [0.5, 0.0]]
    """

    magnitude: float

    def __post_init__(self):
        object.__setattr__(self, "magnitude", as_nonnegative(self.magnitude, "magnitude"))

    @property
    def max_norm(self) -> float:
        return self.magnitude

    def sample(self, t: float, x: np.ndarray, sample: FieldSample, rng: np.random.Generator | None) -> np.ndarray:
        if not isinstance(sample, FieldSample):
            raise TypeError(f"sample must be the FieldSample at (x, t) for Adversarial, got {type(sample).__name__}")
        Dvec = np.asarray(sample.distance_vector, dtype=np.float64)
        dist = np.asarray(sample.distance, dtype=np.float64)
        T = np.asarray(sample.tangent, dtype=np.float64)
        n = Dvec.shape[-1]
        on = dist > 0.0
        away = Dvec / np.where(on, dist, 1.0)[..., None]
        # The fixed normal used on the curve: the axis least aligned with T*, minus its T* part.
        axis = np.argmin(np.abs(T), axis=-1)
        e = np.eye(n)[axis]
        normal = e - T * np.sum(T * e, axis=-1, keepdims=True)
        normal = normal / np.linalg.norm(normal, axis=-1, keepdims=True)
        return self.magnitude * np.where(on[..., None], away, normal)
