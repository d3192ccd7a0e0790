"""The motor bridge's command source with time-stamped execution, as ``sim_node`` has it.

:class:`TimedCommand` is a :class:`~kick_ros.hardware.bridge.CommandSource` that answers
each control period from one of two inputs, by the same rules as ``sim_node``:

* the monitor's approved plan (``/kick/timed_trajectory``), a
  :class:`~kick_ros.actuator.HeldProfile` stamped with its start on the actuators' clock,
  applied by :class:`~kick_ros.actuator.TimedTorqueExecutor`: the period ``[t0, t0 +
  period)`` gets the plan's mean torque over it, zero before the start and after the end;
  a late plan skips (and counts) what has passed, it never shifts a torque in time. The
  plan's start is carried over to the steady clock once, when it arrives
  (:attr:`TimedCommand.plan_start_s`), so that the periods are timed on the steady clock
  without the round-off of epoch seconds, and the bridge puts its period grid on that
  start: each period then holds exactly one of the plan's held values, as in ``sim_node``,
  whose periods fall on the plan's points;
* the latest ``/effort_controller/commands`` command, held, with the bridge's own
  command timeout (:class:`~kick_ros.hardware.bridge.HeldCommand`): a command cancels a
  plan and takes over, as a direct command does in ``sim_node``.

An empty plan cancels (zero torque held). While a plan is loaded and not over, the
monitor's heartbeat (``/kick/monitor_heartbeat``) must come every ``heartbeat_timeout_s``
of steady time; when it goes stale the plan is cancelled and :attr:`TimedCommand.timed_out`
becomes true with :attr:`TimedCommand.timeout_reason` ``"heartbeat timeout"``: the bridge
then does what it does on its command timeout (zero torque, exit motor mode, latched
fault), since both mean the monitor has gone silent with torque on. Silence is only
heard while the bridge listens: when its own control loop did not run for longer than the
heartbeat timeout during a plan (the process or the machine stalled: its executor took no
heartbeats either), the plan is cancelled the same way with the reason ``"control loop
stall"``, not blamed on the monitor.

Clocks (seconds): ``now_s`` arguments are the steady clock (periods, timeouts, heartbeats);
the actuator clock, on which plans are stamped, is injected (the node clock on the leg).
"""
from __future__ import annotations

import threading
from typing import Any, Callable, Sequence

import time

from ..actuator import ExecutionState, HeldProfile, TimedTorqueExecutor
from .bridge import HeldCommand

__all__ = ["TimedCommand"]

ZERO3 = (0.0, 0.0, 0.0)
#: Reads of the clock pair for the offset at most, and the steady bracket around the actuator
#: read that ends them (a read that no other thread interrupted), s.
OFFSET_TRIES = 5
OFFSET_WIDTH_S = 50e-6


class TimedCommand:
    """Timed plans and held commands (see the module docstring). Thread-safe: inputs come
    from the executor's callbacks, the torque is read by the control thread.

    Args:
        command_timeout_s: silence after which a held non-zero command is dropped, s.
        heartbeat_timeout_s: steady-clock silence of the monitor during a plan after which
            the plan is cancelled and the source times out, s (0 = never).
        period_s: the control period, s: each call of :meth:`torque` answers for ``[now_s,
            now_s + period_s)``.
        actuator_clock: the actuator clock now, s (the clock plans are stamped on).
        steady_clock: the steady clock now, s (the clock of the ``now_s`` arguments).
    """

    def __init__(self, *, command_timeout_s: float, heartbeat_timeout_s: float,
                 period_s: float, actuator_clock: Callable[[], float],
                 steady_clock: Callable[[], float] = time.monotonic) -> None:
        self.held = HeldCommand(command_timeout_s)
        self.executor = TimedTorqueExecutor(heartbeat_timeout_s=heartbeat_timeout_s)
        self.period_s = float(period_s)
        self._actuator_clock = actuator_clock
        self._steady_clock = steady_clock
        self.generation = 0
        self.plan_start_s: float | None = None
        self.loaded_s: float | None = None
        self.last_period_s: float | None = None
        self._lock = threading.Lock()
        self._out = ""                # why a plan timed out: "" or a BridgeFault value
        self._last_call_s: float | None = None
        self.heartbeats = 0
        self.last_tau: tuple[float, float, float] = ZERO3

    # ---------------------------------------------------------------- the source
    @property
    def timeout_s(self) -> float:
        """The command timeout, s."""
        return self.held.timeout_s

    @property
    def timeouts(self) -> int:
        """How many times the command timeout has dropped a command."""
        return self.held.timeouts

    @property
    def timed_out(self) -> bool:
        """The held command was dropped for silence, or the heartbeat went stale during a
        plan (until the next input)."""
        return self.held.timed_out or bool(self._out)

    @property
    def timeout_reason(self) -> str:
        """Which timeout: ``"heartbeat timeout"``, ``"control loop stall"`` or ``"command
        timeout"``."""
        return self._out or "command timeout"

    @property
    def timeout_detail(self) -> str:
        """What the timeout was, for the fault's text."""
        if self._out:
            return self.executor.cancel_reason
        return f"no command for more than {self.held.timeout_s * 1e3:g} ms"

    def torque(self, now_s: float) -> tuple[float, float, float]:
        """The torque of the period starting now (steady ``now_s``), N m; zero for a period
        that started before the latest plan arrived."""
        with self._lock:
            gap = None if self._last_call_s is None else now_s - self._last_call_s
            self._last_call_s = float(now_s)
            limit = self.executor.heartbeat_timeout_s
            if gap is not None and limit > 0.0 and gap > limit and self.executor.executing:
                # Not heard is not silent: the heartbeats of the stall may be waiting
                # undelivered, and the plan went unattended for the stall's length.
                self.executor.cancel(
                    f"this bridge's control loop did not run for {gap * 1e3:.3g} ms during the "
                    f"plan (longer than the heartbeat timeout, {limit * 1e3:g} ms): the process "
                    "or the machine stalled")
                self._out = "control loop stall"
            elif self.executor.check(now_s):
                self._out = "heartbeat timeout"
            if self.executor.holding and self.loaded_s is not None and now_s < self.loaded_s:
                # A period that began before the plan arrived (its start read by the control
                # thread, which then waited for the GIL while the plan was loaded): not the
                # plan's. Given to the executor it would apply the plan from a time before
                # it came and count the skipped head from there, short by the stall (seen:
                # timed_skipped_s 0.19 s for a plan 0.2 s late). Zero, as the plan holds
                # before its start; the plan's first period is the next, on its grid.
                tau = ZERO3
            elif self.executor.holding:
                tau = self.executor.torque(now_s, now_s + self.period_s)
                assert tau is not None
                self.last_period_s = now_s
            else:
                tau = self.held.torque(now_s)
            self.last_tau = tau
            return tau

    def clear(self) -> None:
        """Zero torque, no plan, nothing to time out (activation; the control loop starts
        again, its gap since the last period before is no stall)."""
        with self._lock:
            self.held.clear()
            self.executor.release()
            self._out = ""
            self._last_call_s = None

    # ---------------------------------------------------------------- inputs
    def on_command(self, tau: Sequence[float], now_s: float) -> None:
        """A valid direct command ``[ankle, knee, hip]`` (N m) at steady ``now_s``: it
        cancels a plan and is held."""
        with self._lock:
            self.executor.release()
            self._out = ""
            self.held.on_command(tau, now_s)

    def load(self, profile: HeldProfile, now_s: float) -> None:
        """Execute ``profile`` (its start on the actuator clock) in place of any other; zero
        torque held until its start. ``now_s``: steady time of its arrival."""
        offset = self._clock_offset()
        steady = HeldProfile(profile.start_s - offset, profile.times_s, profile.efforts_nm)
        with self._lock:
            self.held.clear()
            self._out = ""
            self.executor.load(steady, now_s)
            self.plan_start_s = steady.start_s
            self.loaded_s = float(now_s)
            self.generation += 1

    def _clock_offset(self) -> float:
        """The actuator clock minus the steady clock, s: the actuator clock read between
        two steady reads, against their midpoint, the tightest of a few tries. (Read once
        each, back to back, a GIL switch between the two reads would shift the plan's
        start on the steady clock, and the skipped head it counts, by the whole stall:
        milliseconds, not the microseconds between two reads.)"""
        best_width, best = float("inf"), 0.0
        for _ in range(OFFSET_TRIES):
            s0 = self._steady_clock()
            a = self._actuator_clock()
            s1 = self._steady_clock()
            if s1 - s0 < best_width:
                best_width, best = s1 - s0, a - 0.5 * (s0 + s1)
            if best_width <= OFFSET_WIDTH_S:
                break
        return best

    def cancel(self, reason: str) -> bool:
        """Stop a loaded plan, zero torque held; False if none was running."""
        with self._lock:
            return self.executor.cancel(reason)

    def heartbeat(self, now_s: float) -> None:
        """The monitor is alive at steady ``now_s``."""
        with self._lock:
            self.heartbeats += 1
            self.executor.heartbeat(now_s)

    # ---------------------------------------------------------------- state
    @property
    def state(self) -> ExecutionState:
        """The executor's state (IDLE: the held command applies)."""
        return self.executor.state

    def status(self) -> dict[str, Any]:
        """Diagnostic values (units in the keys)."""
        with self._lock:
            out: dict[str, Any] = dict(self.executor.status())
            out.update(heartbeat_timeout_s=self.executor.heartbeat_timeout_s,
                       heartbeats=self.heartbeats)
            return out
