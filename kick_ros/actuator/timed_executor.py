"""A torque plan executed by time at the actuator side (no rclpy).

The monitor approves a plan before the kick and hands it over once; the actuator side
then applies it **by its own clock**, period by period, the way ros2_control's
joint_trajectory_controller executes a trajectory. A message that arrives late cannot
shift a torque in time: the torque of a period is the plan's torque at that period's
time, whenever the plan arrived, and a part of the plan whose time has passed before it
arrived is skipped (and counted), never applied later.

:class:`HeldProfile` is the plan as the actuators apply it: effort ``k`` is held from
``start_s + times_s[k]`` to ``start_s + times_s[k + 1]``, zero before the start and from
the last point on. Its consumption :attr:`HeldProfile.J` is exact for what is applied
when the actuator's periods fall on the points; for any other periods the actuator
applies the mean of the profile over each period (:meth:`HeldProfile.mean`), whose
consumption is never larger (Jensen: ``mean(tau)^2 <= mean(tau^2)``). So the monitor's
check ``J <= budget left`` bounds what the actuators can spend on the plan, whatever the
scheduler does.

:class:`TimedTorqueExecutor` holds one profile at a time: it answers "what torque over
``[t0, t1)`` of the actuator clock", ends with zero after the plan, is cancelled by a
direct command or a stop, and drops to zero when the monitor's heartbeat goes stale on
the steady clock (the actuator side's own timeout: a dead monitor cannot stop it).
Clocks are injected (seconds): the actuator clock (sim time in simulation, the driver's
clock on the leg) as arguments, the steady clock as ``now_s`` arguments.
"""
from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from enum import Enum

import numpy as np

__all__ = ["ExecutionState", "HeldProfile", "ProfileError", "TimedTorqueExecutor"]

ZERO3: tuple[float, float, float] = (0.0, 0.0, 0.0)


class ProfileError(ValueError):
    """A held profile that cannot be executed (shape, order, non-finite values)."""


@dataclass(frozen=True)
class HeldProfile:
    """Efforts held piecewise constant in time (see the module docstring).

    Attributes:
        start_s: start on the actuator clock, s.
        times_s: (n,) offsets from the start, s, strictly increasing, ``times_s[0] >= 0``.
        efforts_nm: (n, 3) efforts in N m (ankle, knee, hip); row k is held over
            ``[times_s[k], times_s[k+1])``; the last row is not applied (zero from there on).
    """

    start_s: float
    times_s: np.ndarray
    efforts_nm: np.ndarray

    def __post_init__(self) -> None:
        t = np.asarray(self.times_s, dtype=float)
        e = np.asarray(self.efforts_nm, dtype=float)
        if not math.isfinite(float(self.start_s)):
            raise ProfileError(f"start_s: must be finite, got {self.start_s!r}")
        if t.ndim != 1 or t.size < 2:
            raise ProfileError(f"times_s: expected at least 2 points, got shape {t.shape}")
        if e.shape != (t.size, 3):
            raise ProfileError(f"efforts_nm: expected shape ({t.size}, 3), got {e.shape}")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(e))):
            raise ProfileError("times_s / efforts_nm: non-finite values")
        if t[0] < 0.0 or np.any(np.diff(t) <= 0.0):
            raise ProfileError("times_s: must start >= 0 and increase strictly")
        object.__setattr__(self, "start_s", float(self.start_s))
        object.__setattr__(self, "times_s", t)
        object.__setattr__(self, "efforts_nm", e)

    @property
    def end_s(self) -> float:
        """Actuator-clock time from which the profile applies zero, s."""
        return self.start_s + float(self.times_s[-1])

    @property
    def J(self) -> float:
        """``int sum_i tau_i^2 dt`` of the held efforts, N^2 m^2 s (exact)."""
        p = np.sum(self.efforts_nm[:-1] ** 2, axis=1)
        return float(np.sum(p * np.diff(self.times_s)))

    @property
    def peak_nm(self) -> tuple[float, float, float]:
        """Largest |effort| applied per joint, N m."""
        peak = np.max(np.abs(self.efforts_nm[:-1]), axis=0)
        return float(peak[0]), float(peak[1]), float(peak[2])

    def mean(self, t0: float, t1: float) -> tuple[float, float, float]:
        """Mean effort over ``[t0, t1)`` of the actuator clock (``t1 > t0``), N m: the
        exact integral of the held pieces divided by ``t1 - t0``."""
        a, b = float(t0) - self.start_s, float(t1) - self.start_s
        if not b > a:
            raise ProfileError(f"mean: empty interval [{t0}, {t1})")
        t = self.times_s
        # On an absolute clock (steady seconds ~1e4) a period's ends are known to ~4e-12 s:
        # an end that close to a knot is on it, or the period picks up a sliver of the next
        # piece (4e-9 N m at a 1 N m step) that no plan asked for.
        snapped = _snap(t, a), _snap(t, b)
        if snapped[1] > snapped[0]:
            a, b = snapped
        lo, hi = max(a, float(t[0])), min(b, float(t[-1]))
        if hi <= lo:
            return ZERO3
        k0 = max(0, bisect.bisect_right(t, lo) - 1)
        acc = np.zeros(3)
        k = k0
        while k < t.size - 1 and t[k] < hi:
            seg = min(hi, float(t[k + 1])) - max(lo, float(t[k]))
            if seg > 0.0:
                acc += self.efforts_nm[k] * seg
            k += 1
        acc /= (b - a)
        return float(acc[0]), float(acc[1]), float(acc[2])


#: Distance within which a period's end is taken to be on a knot of the plan, s.
KNOT_SNAP_S = 1e-9


def _snap(knots: np.ndarray, x: float) -> float:
    k = bisect.bisect_left(knots, x)
    for j in (k - 1, k):
        if 0 <= j < knots.size and abs(float(knots[j]) - x) <= KNOT_SNAP_S:
            return float(knots[j])
    return x


class ExecutionState(str, Enum):
    """Where the executor stands (the value is what diagnostics say)."""

    IDLE = "idle"              # no plan: the caller applies its held command
    WAITING = "waiting"        # a plan is loaded, its start is still ahead: zero torque
    RUNNING = "running"        # applying the plan
    DONE = "done"              # past its end: zero torque
    CANCELLED = "cancelled"    # stopped (command, stop, heartbeat timeout): zero torque


class TimedTorqueExecutor:
    """Applies one :class:`HeldProfile` by the actuator clock (see the module docstring).

    Args:
        heartbeat_timeout_s: steady-clock silence of the monitor after which a loaded plan
            is cancelled (zero torque), s; 0 = never.
    """

    def __init__(self, *, heartbeat_timeout_s: float) -> None:
        if not (math.isfinite(heartbeat_timeout_s) and heartbeat_timeout_s >= 0.0):
            raise ValueError(f"heartbeat_timeout_s: must be >= 0, got {heartbeat_timeout_s!r}")
        self.heartbeat_timeout_s = float(heartbeat_timeout_s)
        self.state = ExecutionState.IDLE
        self.profile: HeldProfile | None = None
        self.cancel_reason = ""
        self._last_beat_s: float | None = None
        # Counters (for diagnostics).
        self.loaded = 0
        self.cancels = 0
        self.heartbeat_timeouts = 0
        self.periods_applied = 0
        self.skipped_s = 0.0          # plan time that had passed when the plan arrived
        self._first_period = True

    @property
    def holding(self) -> bool:
        """True while the executor, not the caller's command, decides the torque."""
        return self.state is not ExecutionState.IDLE

    @property
    def executing(self) -> bool:
        """True while a plan is loaded and not yet over (waiting or running)."""
        return self.state in (ExecutionState.WAITING, ExecutionState.RUNNING)

    def load(self, profile: HeldProfile, now_s: float) -> None:
        """Execute ``profile`` (replacing any other); ``now_s`` steady time counts as a
        heartbeat (the monitor just sent it)."""
        self.profile = profile
        self.state = ExecutionState.WAITING
        self.cancel_reason = ""
        self.loaded += 1
        self.skipped_s = 0.0
        self._first_period = True
        self._last_beat_s = float(now_s)

    def heartbeat(self, now_s: float) -> None:
        """The monitor is alive at steady time ``now_s``."""
        self._last_beat_s = float(now_s)

    def cancel(self, reason: str) -> bool:
        """Stop a loaded plan: zero torque until :meth:`release`; False if nothing ran."""
        if not self.executing:
            return False
        self.state = ExecutionState.CANCELLED
        self.cancel_reason = reason
        self.cancels += 1
        return True

    def release(self) -> None:
        """A direct command takes over: back to IDLE (the caller applies its command)."""
        if self.executing:
            self.cancel("direct command")
        self.state = ExecutionState.IDLE

    def check(self, now_s: float) -> bool:
        """Steady-clock check: True once, when a stale heartbeat cancels the plan."""
        if not self.executing or self.heartbeat_timeout_s <= 0.0 or self._last_beat_s is None:
            return False
        if now_s - self._last_beat_s <= self.heartbeat_timeout_s:
            return False
        self.heartbeat_timeouts += 1
        self.cancel(f"no heartbeat from the monitor for {1e3 * (now_s - self._last_beat_s):.3g}"
                    f" ms (timeout {1e3 * self.heartbeat_timeout_s:g} ms)")
        return True

    def torque(self, t0: float, t1: float) -> tuple[float, float, float] | None:
        """Torque to apply over ``[t0, t1)`` of the actuator clock, N m; None when IDLE
        (the caller holds its own command)."""
        if self.state is ExecutionState.IDLE:
            return None
        if not self.executing:
            return ZERO3
        assert self.profile is not None
        p = self.profile
        if self._first_period:
            self._first_period = False
            # what the plan lost: its own time that had passed, at most all of it (a plan
            # that came after its end lost its length, not the wait past its end; the
            # bridge's warning says the same)
            self.skipped_s = max(0.0, min(float(t0), p.end_s) - p.start_s)
        if t0 >= p.end_s:
            self.state = ExecutionState.DONE
            return ZERO3
        if t1 <= p.start_s:
            return ZERO3
        self.state = ExecutionState.RUNNING
        self.periods_applied += 1
        return p.mean(t0, t1)

    def status(self) -> dict[str, object]:
        """Values for diagnostics (units in the keys)."""
        p = self.profile
        return {"timed_state": self.state.value,
                "timed_start_s": None if p is None else p.start_s,
                "timed_end_s": None if p is None else p.end_s,
                "timed_loaded": self.loaded,
                "timed_periods_applied": self.periods_applied,
                "timed_skipped_s": self.skipped_s,
                "timed_cancels": self.cancels,
                "timed_cancel_reason": self.cancel_reason,
                "heartbeat_timeouts": self.heartbeat_timeouts}
