"""The one data structure every figure reads: a kick as simulated, as recorded, or both.

:mod:`kick_ros.plots.sources` fills it from a plan file (simulated offline), a run folder
of ``kick run`` (plan, summary, bag, optimiser history) or a recorded MCAP bag. Times are
in s from the start of the kick (t = 0: at rest, toe on the wall), angles in rad, torques
in N m, forces in N, SI throughout.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from kick_ros.core.params import RobotParams
from kick_ros.core.plan import KickPlan
from kick_ros.core.simulate import KickResult

__all__ = ["Signal", "KickSeries", "Fault", "PlanPoints", "Recording", "History", "KickData"]


@dataclass(frozen=True)
class Signal:
    """Samples of one quantity: ``t`` (n,) in s and ``y`` (n,) or (n, k)."""

    t: np.ndarray
    y: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "t", np.asarray(self.t, dtype=float).reshape(-1))
        object.__setattr__(self, "y", np.asarray(self.y, dtype=float))
        if self.y.shape[:1] != self.t.shape:
            raise ValueError(f"Signal: {self.t.shape[0]} times but y of shape {self.y.shape}")

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def window(self, t0: float, t1: float) -> "Signal":
        """The samples with ``t0 <= t <= t1``."""
        keep = (self.t >= t0) & (self.t <= t1)
        return Signal(self.t[keep], self.y[keep])

    def period(self) -> float:
        """Median spacing of the samples in s (0 with fewer than two distinct times)."""
        dt = np.diff(self.t)
        dt = dt[dt > 0.0]
        return float(np.median(dt)) if dt.size else 0.0

    def gaps(self, *, factor: float = 3.0) -> list[tuple[float, float]]:
        """Intervals (s) between consecutive samples longer than ``factor`` periods."""
        period = self.period()
        if period <= 0.0:
            return []
        dt = np.diff(self.t)
        return [(float(self.t[k]), float(self.t[k + 1]))
                for k in np.nonzero(dt > factor * period)[0]]

    def broken_at_gaps(self, *, factor: float = 3.0) -> "Signal":
        """A copy with a row of nan inserted in every gap, so that plotted lines break
        there instead of bridging missing samples."""
        gaps = self.gaps(factor=factor)
        if not gaps:
            return self
        t, y = list(self.t), list(self.y)
        nan_row = np.full(self.y.shape[1:], np.nan)
        for t0, t1 in reversed(gaps):
            k = int(np.searchsorted(self.t, t1))
            t.insert(k, 0.5 * (t0 + t1))
            y.insert(k, nan_row)
        return Signal(np.array(t), np.array(y))

    def has_sample_near(self, time: float, *, factor: float = 1.5) -> bool:
        """A sample lies within ``factor`` periods of ``time``."""
        if len(self) == 0:
            return False
        k = int(np.searchsorted(self.t, time))
        near = min(abs(self.t[j] - time) for j in (k - 1, k) if 0 <= j < len(self))
        return near <= max(factor * self.period(), 1e-9)

    def at(self, times: np.ndarray | float) -> np.ndarray:
        """Linear interpolation at ``times`` (clamped to the first/last sample)."""
        times = np.asarray(times, dtype=float)
        if self.y.ndim == 1:
            return np.interp(times, self.t, self.y)
        return np.stack([np.interp(times, self.t, self.y[:, k]) for k in range(self.y.shape[1])],
                        axis=-1)


@dataclass(frozen=True)
class KickSeries:
    """One kick's time histories in the model's quantities, simulated or recorded.

    Attributes:
        label: ``"simulated"`` or ``"recorded"`` (legend text).
        posture: generalised coordinates z = [y4, phi1, phi2, phi3] (m, rad), y (n, 4).
        torque: joint torques ankle, knee, hip in N m, y (n, 3).
        torque_is_step: torques are a zero-order hold of commands (drawn as steps).
        normal_force: f_N in N, y (n,).
        impact: f_N sampled densely over the impact (or the contact's peak), y (n,);
            None when there was no contact or no denser samples exist.
        reactions: the model's joint reaction forces (simulated only), y (n, 8) as in
            :class:`kick_ros.core.simulate.Trajectory`.
        cog: whole-leg centre of gravity height G_y (m) and rate dG_y/dt (m/s), y (n, 2).
        takeoff_time, takeoff_velocity: s and m/s, None without take-off.
        contact_window: (start, end) in s of the contact that ended in the take-off.
    """

    label: str
    posture: Signal | None = None
    torque: Signal | None = None
    torque_is_step: bool = False
    normal_force: Signal | None = None
    impact: Signal | None = None
    reactions: Signal | None = None
    cog: Signal | None = None
    takeoff_time: float | None = None
    takeoff_velocity: float | None = None
    contact_window: tuple[float, float] | None = None


@dataclass(frozen=True)
class Fault:
    """A fault reported on ``/diagnostics`` (level ERROR): time in s, status name, message."""

    t: float
    name: str
    message: str


@dataclass(frozen=True)
class PlanPoints:
    """The planned trajectory as published on ``/kick/plan`` (relative joint angles).

    Attributes:
        t: ``time_from_start`` of each point, s.
        positions: planned joint angles ankle, knee, hip, rad, (n, 3) (nan if absent).
        velocities: rad/s, (n, 3) (nan if absent).
        effort: planned torques, N m, (n, 3) (nan if absent).
    """

    t: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    effort: np.ndarray


@dataclass(frozen=True)
class Recording:
    """What a bag holds about one kick.

    Attributes:
        path: the bag folder (or ``.mcap`` file).
        counts: messages per topic in the bag.
        missing: topics of the contract the bag does not hold (or holds no message of).
        series: the recorded kick in model quantities (posture from the joint states,
            torque from ``/effort_controller/commands``, f_N from ``/toe_force/wrench``).
        joint_angles: measured relative angles ankle, knee, hip (rad) and rail y4 (m),
            y (n, 4).
        joint_effort: torques reported on ``/joint_states`` (applied), N m, y (n, 3).
        commands: ``/effort_controller/commands`` (what reached the actuators), y (n, 3).
        requests: ``/kick/torque_request`` (what the optimiser asked for), y (n, 3).
        plan_points: ``/kick/plan`` (last message), None if absent.
        faults: every new ERROR on ``/diagnostics``, in time order.
        budget_used: the monitor's own count of int sum tau^2 dt over time (from
            ``/diagnostics`` key ``budget_used_n2m2s``), y (n,).
        diagnostics: the last value of each key of the monitor's diagnostic status.
        time_base: how bag times were turned into kick times (one line, for the report).
    """

    path: Path
    counts: dict[str, int]
    missing: tuple[str, ...]
    series: KickSeries
    joint_angles: Signal | None = None
    joint_effort: Signal | None = None
    commands: Signal | None = None
    requests: Signal | None = None
    plan_points: PlanPoints | None = None
    faults: tuple[Fault, ...] = ()
    budget_used: Signal | None = None
    diagnostics: dict[str, str] = field(default_factory=dict)
    time_base: str = ""

    def diagnostic_float(self, key: str) -> float | None:
        """A diagnostic value as a float, None if absent or not a number."""
        try:
            value = float(self.diagnostics[key])
        except (KeyError, ValueError):
            return None
        return value if np.isfinite(value) else None


@dataclass(frozen=True)
class History:
    """An optimiser's convergence history (one seed): one row per generation.

    Attributes:
        label: legend text (the seed, or the file's folder).
        path: the CSV file.
        generation: 1, 2, ...
        best_velocity: take-off velocity of the best individual, m/s (nan while none is
            feasible).
        feasible_fraction: share of the population within the budget tolerance.
        beta: budget tolerance of that generation, N^2 m^2 s (nan if not recorded).
        columns: every column of the CSV as float arrays.
    """

    label: str
    path: Path
    generation: np.ndarray
    best_velocity: np.ndarray
    feasible_fraction: np.ndarray
    beta: np.ndarray
    columns: dict[str, np.ndarray] = field(default_factory=dict)


@dataclass(frozen=True)
class KickData:
    """A kick and all that is known about it, whatever the source.

    Attributes:
        name: short name (file or folder stem) for titles and file names.
        source: the path given.
        kind: ``"plan"``, ``"run"``, ``"bag"`` or ``"history"``.
        params: the leg used to simulate and to draw.
        plan: the plan, if the source holds one.
        result: the offline simulation of the plan (scalars), if there is a plan.
        predicted: the simulated kick's time histories, if there is a plan.
        recording: the recorded kick, if the source holds a bag.
        summary: ``summary.json`` of a run folder (empty otherwise).
        histories: optimiser histories found with the source.
        warnings: one line each: what is missing and which figures are skipped.
        documents: JSON files found with the source, by file name (``summary.json``,
            ``result.json`` of ``kick optimize``), for the report's settings.
    """

    name: str
    source: Path
    kind: str
    params: RobotParams
    plan: KickPlan | None = None
    result: KickResult | None = None
    predicted: KickSeries | None = None
    recording: Recording | None = None
    summary: dict[str, Any] = field(default_factory=dict)
    histories: tuple[History, ...] = ()
    warnings: tuple[str, ...] = ()
    documents: dict[str, dict[str, Any]] = field(default_factory=dict)

    @property
    def faults(self) -> tuple[Fault, ...]:
        """Faults of the recording (none without a bag)."""
        return self.recording.faults if self.recording is not None else ()

    @property
    def main_series(self) -> KickSeries | None:
        """The kick to draw first: the recorded one if any, else the simulated one."""
        if self.recording is not None:
            return self.recording.series
        return self.predicted
