"""Hook for the take-off report: predicted versus realised take-off velocity.

The monitor node feeds every valid ``/joint_states`` and ``/toe_force/wrench`` sample to a
:class:`TakeoffObserver` and puts :meth:`TakeoffObserver.report` on ``/diagnostics``.
Detection of contact, take-off and the take-off COG velocity belongs to the science core
(the same code that runs offline); this class keeps the samples' latest values and counts
and leaves :meth:`_detect` for that code to fill in.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

__all__ = ["TakeoffObserver", "TakeoffReport"]


@dataclass(frozen=True)
class TakeoffReport:
    """What the monitor knows about the kick's take-off.

    Attributes:
        predicted_velocity_mps: the plan's predicted take-off COG velocity dG_y/dt, m/s.
        realised_velocity_mps: the measured one, m/s (None until a take-off is seen).
        takeoff_time_s: time of take-off on the samples' clock (sim time), s.
        in_contact: whether the toe currently pushes on the wall (f_N > 0), None if unknown.
        n_joint_states: samples seen.
        n_wrenches: samples seen.
    """

    predicted_velocity_mps: float | None = None
    realised_velocity_mps: float | None = None
    takeoff_time_s: float | None = None
    in_contact: bool | None = None
    n_joint_states: int = 0
    n_wrenches: int = 0


class TakeoffObserver:
    """Collects joint states and toe wrenches; reports take-off (see module docstring)."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        """Forget everything but the prediction (a new kick)."""
        self._predicted: float | None = getattr(self, "_predicted", None)
        self._realised: float | None = None
        self._takeoff_time: float | None = None
        self._last_state: tuple[float, tuple[float, ...], tuple[float, ...]] | None = None
        self._last_force: tuple[float, float, float] | None = None
        self._n_states = 0
        self._n_wrenches = 0

    def set_prediction(self, velocity_mps: float | None) -> None:
        """The plan's predicted take-off velocity (m/s), or None if unknown."""
        if velocity_mps is not None and not math.isfinite(velocity_mps):
            raise ValueError(f"velocity_mps: must be finite, got {velocity_mps}")
        self._predicted = None if velocity_mps is None else float(velocity_mps)

    def on_joint_state(self, t_s: float, positions: Sequence[float],
                       velocities: Sequence[float]) -> None:
        """One joint state at time ``t_s`` (s): positions and velocities in the order
        ankle, knee, hip (rad, rad/s), rail (m, m/s); velocities may be empty."""
        self._last_state = (float(t_s), tuple(positions), tuple(velocities))
        self._n_states += 1
        self._detect()

    def on_wrench(self, t_s: float, f_t_n: float, f_n_n: float) -> None:
        """One toe wrench at ``t_s`` (s): tangential and normal force of the wall, N."""
        self._last_force = (float(t_s), float(f_t_n), float(f_n_n))
        self._n_wrenches += 1
        self._detect()

    def _detect(self) -> None:
        """Update contact / take-off / realised velocity from the samples.

        Left for the core's take-off detector (the offline code); until then the report
        carries the prediction and the contact flag only.
        """

    def report(self) -> TakeoffReport:
        """The current take-off report."""
        contact = None if self._last_force is None else self._last_force[2] > 0.0
        return TakeoffReport(self._predicted, self._realised, self._takeoff_time, contact,
                             self._n_states, self._n_wrenches)
