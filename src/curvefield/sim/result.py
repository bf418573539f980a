"""The result object every simulation returns (DESIGN rule 4)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .._validate import as_time

if TYPE_CHECKING:
    from matplotlib.axes import Axes

__all__ = ["SimulationResult", "STATUSES", "largest_after"]

# What a run can end as. "success": ran to the final time; "end reached": the run ended
# at the final endpoint of an open curve (the closest point is the endpoint); "infeasible": the task breaks an
# assumption of the paper or a limit of the robot (see message); "step too coarse": the
# fixed time step cannot resolve the curve (a step longer than its bends' radius), so the
# run says nothing about the paper's continuous-time guarantees; "diverged": the state
# left the finite range; "step limit": the step cap was hit before the final time.
STATUSES = ("success", "end reached", "infeasible", "step too coarse", "diverged", "step limit")


@dataclass(frozen=True)
class SimulationResult:
    """A simulated run: times, states, distances to the curve and how it ended.

    Attributes
    ----------
    t : ndarray (T,)
        Times, seconds.
    x : ndarray (T, n)
        Positions (the field's space: task space, or joint space for an arm).
    distance : ndarray (T,)
        ``D(x(t), t)`` (eq. 4).
    command : ndarray (T, n)
        The field ``Psi(x(t), t)`` sent to the robot.
    status : str
        One of :data:`STATUSES`.
    message : str
        Why the run ended, in words.
    """

    t: np.ndarray
    x: np.ndarray
    distance: np.ndarray
    command: np.ndarray
    status: str
    message: str

    @property
    def success(self) -> bool:
        """True when the run ended as planned ("success" or "end reached")."""
        return self.status in ("success", "end reached")

    def plot(self, ax: Axes | None = None, bound: float | None = None) -> Axes:
        """Plot ``D(t)`` (and a horizontal ``bound``, e.g. the tube radius); returns the axes."""
        import matplotlib.pyplot as plt  # optional dependency: the 'plot' extra

        if ax is None:
            _, ax = plt.subplots()
        ax.plot(self.t, self.distance, color="tab:blue", label="D(t)")
        if bound is not None:
            ax.axhline(bound, color="tab:red", label="tube radius (eq. 32)")
        ax.set_xlabel("t [s]")
        ax.set_ylabel("distance to the curve")
        ax.legend()
        return ax


def largest_after(t: np.ndarray, values: np.ndarray, after: float) -> float:
    """The largest of ``values (T,)`` at the times ``t (T,) >= after``: ``Delta_u`` of
    Prop. 3 estimated from a run's log of ``|Psi - v|``."""
    after = as_time(after, "after")
    sel = t >= after
    if not sel.any():
        raise ValueError(f"after must be at most the final time {t[-1]}, got {after}")
    return float(np.max(values[sel]))
