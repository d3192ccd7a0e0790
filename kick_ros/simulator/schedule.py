"""When the simulator steps: hold, lockstep, real-time pacing, pause, stop (no rclpy).

``sim_node`` integrates the leg in periods of ``1 / publish_rate_hz`` seconds of sim time
and publishes the state after each. :class:`SimSchedule` decides how many periods to
integrate at each event (a command arrived, a wall-clock tick), from the node's
parameters, so that the node itself only steps, publishes and reports.

Modes:

* ``HELD``: after activation and after a reset the leg is at rest in its initial posture
  and sim time stays at 0 until the first command with a non-zero torque (with
  ``hold_until_command``). Nothing is lost: with no gravity, at rest, toe touching and zero
  torque the leg is in equilibrium, so holding time still is exact. It makes sim time 0
  the first instant of the kick, whenever the controller starts.
* ``RUNNING`` at ``real_time_factor > 0``: paced by the wall clock (steady), sim time =
  rtf x wall time since the run (re)started, integrated in whole periods at each tick.
* ``RUNNING`` at ``real_time_factor == 0`` (lockstep, as fast as possible while still
  serving commands): after each period the simulator waits for the next command, at most
  ``lockstep_timeout_s`` of wall time, and integrates the next period as soon as it
  arrives. A controller that answers each ``/clock`` tick with one command therefore has
  every command applied over exactly the period it was computed for, however slow or
  fast the machine. When a wait times out (no controller, or it stopped) the simulator
  keeps the held command (a motor driver does) and runs free, as fast as it can, until a
  command arrives again.
* ``PAUSED`` (service) and ``STOPPED`` (``stop_time_s`` reached): time stands still.
"""
from __future__ import annotations

import math
from enum import Enum

__all__ = ["SimMode", "SimSchedule"]


class SimMode(str, Enum):
    """Where the simulator stands (the value is what diagnostics say)."""

    HELD = "held"
    RUNNING = "running"
    PAUSED = "paused"
    STOPPED = "stopped"


class SimSchedule:
    """How many periods to integrate, event by event (see the module docstring).

    Args:
        rate_hz: periods per second of sim time.
        real_time_factor: 0 = lockstep, else sim seconds per wall second.
        lockstep_timeout_s: wall time a lockstep period waits for a command, s.
        hold_until_command: start HELD (see the module docstring).
        stop_time_s: sim time at which to stop (0 = never), s.
        max_steps_per_tick: most periods integrated in one tick (keeps the node responsive).
    """

    def __init__(self, *, rate_hz: float, real_time_factor: float, lockstep_timeout_s: float,
                 hold_until_command: bool, stop_time_s: float = 0.0,
                 max_steps_per_tick: int = 50) -> None:
        self.rate_hz = float(rate_hz)
        self.rtf = float(real_time_factor)
        self.lockstep_timeout_s = float(lockstep_timeout_s)
        self.hold_until_command = bool(hold_until_command)
        self.stop_steps = (int(math.floor(stop_time_s * self.rate_hz + 1e-9))
                           if stop_time_s > 0.0 else None)
        self.max_steps_per_tick = int(max_steps_per_tick)
        self.timeouts = 0
        self.reset(0.0)

    @property
    def lockstep(self) -> bool:
        """True at real_time_factor 0."""
        return self.rtf == 0.0

    def reset(self, now_s: float) -> None:
        """Sim time 0: HELD (or RUNNING without hold_until_command)."""
        self.k = 0
        self.mode = SimMode.HELD if self.hold_until_command else SimMode.RUNNING
        self._resume_mode = self.mode
        self._resume_awaiting = False
        self.flowing = False
        self.awaiting = False
        self.deadline_s = math.inf
        self.run_wall_s: float | None = None
        self.run_k = 0
        if self.mode is SimMode.RUNNING:
            self._start(now_s)

    def _start(self, now_s: float) -> None:
        self.mode = SimMode.RUNNING
        self._anchor_wall = now_s
        self._anchor_k = self.k
        if self.run_wall_s is None:
            self.run_wall_s, self.run_k = now_s, self.k

    # ------------------------------------------------------------------ events
    def on_command(self, tau: tuple[float, float, float], now_s: float) -> int:
        """A valid command arrived: periods to integrate now (with it held)."""
        if self.mode is SimMode.HELD:
            if not any(tau):
                return 0
            self._start(now_s)
            self.flowing = True
            return 1 if self.lockstep else 0
        if self.mode is not SimMode.RUNNING or not self.lockstep:
            return 0
        if self.awaiting or not self.flowing:
            self.flowing = True
            return self._capped(1)
        return 0

    def release(self, now_s: float) -> bool:
        """Start the kick without a command (a timed plan arrived): HELD -> RUNNING; in
        lockstep the sim then runs free, the plan's torques coming from the actuator clock.
        False when not HELD."""
        if self.mode is not SimMode.HELD:
            return False
        self._start(now_s)
        return True

    def next_due_s(self) -> float | None:
        """Wall time (s) at which the next period falls due when running paced, else None."""
        if self.mode is not SimMode.RUNNING or self.lockstep:
            return None
        return self._anchor_wall + (self.k + 1 - self._anchor_k) / (self.rtf * self.rate_hz)

    def on_tick(self, now_s: float) -> int:
        """A wall-clock tick: periods to integrate now."""
        if self.mode is not SimMode.RUNNING:
            return 0
        if self.lockstep:
            if self.flowing and self.awaiting:
                if now_s < self.deadline_s:
                    return 0
                self.timeouts += 1
                self.flowing = False
            return self._capped(self.max_steps_per_tick)
        due = self._anchor_k + int(math.floor((now_s - self._anchor_wall) * self.rtf
                                              * self.rate_hz + 1e-9)) - self.k
        return self._capped(min(max(due, 0), self.max_steps_per_tick))

    def stepped(self, n: int, now_s: float) -> None:
        """``n`` periods were integrated (``now_s`` after them)."""
        self.k += n
        if self.lockstep and self.flowing:
            self.awaiting = True
            self.deadline_s = now_s + self.lockstep_timeout_s
        if self.stop_steps is not None and self.k >= self.stop_steps:
            self.mode = SimMode.STOPPED
            self.awaiting = False

    def _capped(self, n: int) -> int:
        if self.stop_steps is not None:
            n = min(n, self.stop_steps - self.k)
        return max(n, 0)

    def pause(self, paused: bool, now_s: float) -> bool:
        """Pause (True) or resume (False); False if that changes nothing."""
        if paused:
            if self.mode in (SimMode.PAUSED, SimMode.STOPPED):
                return False
            self._resume_mode = self.mode
            self._resume_awaiting = self.awaiting
            self.mode = SimMode.PAUSED
            self.awaiting = False
            return True
        if self.mode is not SimMode.PAUSED:
            return False
        if self._resume_mode is SimMode.RUNNING:
            self._start(now_s)  # a lockstep run waiting for a command waits again, afresh
            self.awaiting = self._resume_awaiting
            self.deadline_s = now_s + self.lockstep_timeout_s
        else:
            self.mode = self._resume_mode
        return True

    @property
    def free_running(self) -> bool:
        """Lockstep without a command stream: integrate as fast as possible."""
        return self.mode is SimMode.RUNNING and self.lockstep and not self.flowing

    def measured_rtf(self, now_s: float) -> float | None:
        """Sim time per wall time since the first start (None before it)."""
        if self.run_wall_s is None or now_s <= self.run_wall_s:
            return None
        return (self.k - self.run_k) / self.rate_hz / (now_s - self.run_wall_s)

