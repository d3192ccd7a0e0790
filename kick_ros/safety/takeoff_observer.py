"""Take-off report of the monitor: predicted versus realised take-off velocity.

The monitor node feeds every valid ``/joint_states`` and ``/toe_force/wrench`` sample to a
:class:`TakeoffObserver` and puts :meth:`TakeoffObserver.report` on ``/diagnostics``.
Detection of contact, take-off and the take-off COG velocity is the science core's
:class:`kick_ros.core.takeoff_detector.TakeoffDetector` (the same code that runs offline); this
class only adapts it and holds the prediction (set by whoever knows the plan's offline
result: :meth:`TakeoffObserver.set_prediction`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

from ..core.takeoff_detector import TakeoffDetector

__all__ = ["TakeoffObserver", "TakeoffReport"]


@dataclass(frozen=True)
class TakeoffReport:
    """What the monitor knows about the kick's take-off.

    Attributes:
        predicted_velocity_mps: the plan's predicted take-off COG velocity dG_y/dt, m/s.
        realised_velocity_mps: the measured one, m/s (None until a take-off is seen).
        takeoff_time_s: time of take-off on the samples' clock (sim time), s.
        in_contact: whether the toe pushed on the wall at the last force sample
            (f_N > 0), None if unknown.
        n_joint_states: joint-state samples seen since the last reset.
        n_wrenches: wrench samples seen since the last reset.
    """

    predicted_velocity_mps: float | None = None
    realised_velocity_mps: float | None = None
    takeoff_time_s: float | None = None
    in_contact: bool | None = None
    n_joint_states: int = 0
    n_wrenches: int = 0


class TakeoffObserver:
    """Feeds a core take-off detector and reports predicted versus realised.

    Args:
        detector: the detector to feed (default: a :class:`TakeoffDetector` of the
            paper's leg).
    """

    def __init__(self, detector: TakeoffDetector | None = None) -> None:
        self.detector = detector if detector is not None else TakeoffDetector()
        self._predicted: float | None = None
        self._n_states = 0
        self._n_wrenches = 0

    def reset(self) -> None:
        """Forget the samples (a new kick); the prediction stays until set again."""
        self.detector.reset()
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
        ankle, knee, hip (rad, rad/s), rail (m, m/s); velocities may be empty (then the
        sample cannot give a velocity and is ignored by the detector)."""
        self._n_states += 1
        self.detector.add_joint_state(t_s, positions, velocities)

    def on_wrench(self, t_s: float, f_t_n: float, f_n_n: float) -> None:
        """One toe wrench at ``t_s`` (s): tangential and normal force of the wall, N."""
        self._n_wrenches += 1
        self.detector.add_wrench(t_s, f_t_n, f_n_n)

    def report(self) -> TakeoffReport:
        """The current take-off report."""
        result = self.detector.result
        return TakeoffReport(self._predicted,
                             None if result is None else result.velocity,
                             None if result is None else result.takeoff_time,
                             self.detector.in_contact, self._n_states, self._n_wrenches)
