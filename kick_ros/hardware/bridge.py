"""The motor bridge's logic, without ROS: motors up and down, one control period, faults.

:class:`BridgeCore` drives the three MIT-mode motors of a
:class:`~kick_ros.hardware.motors.HardwareConfig` over python-can buses:

* :meth:`BridgeCore.activate`: (optionally ``set zero``), ``enter motor mode`` to every
  motor, and a reply from each within a timeout, else every motor is sent ``exit motor
  mode`` and :class:`~kick_ros.core.errors.HardwareError` names the silent ones;
* :meth:`BridgeCore.step`, once per control period: read every frame that came in (motor
  replies, the rail encoder, the toe force sensor), check that every motor still answers
  (a command of its unanswered for ``reply_timeout_s`` is a fault; a stall of the bridge
  itself, which sends nothing, is not),
  ask the :class:`CommandSource` for the joint torques, clamp each to the motor's
  ``torque_limit_nm`` and send one pure-torque command (kp = kd = 0) per motor;
* faults (a motor silent for ``reply_timeout_s``, the source's command or heartbeat
  timeout or its control loop's stall, an e-stop, a bus error): zero torque to every motor still answering, then ``exit motor
  mode`` to all, latched until the next :meth:`activate`. :meth:`deactivate` does the
  same without a fault.

Frames that do not fit the protocol (wrong length, unknown id, error and remote frames)
are counted per reason and never applied. On a multicast bus the bridge also hears its
own commands (frames of 8 bytes on a motor's id): counted apart, as ``echoes``.

:class:`CommandSource` is the one thing that decides the torque of a period:
:class:`HeldCommand` (the latest ``/effort_controller/commands`` held, as ros2_control's
``JointGroupEffortController`` holds it, plus the actuator side's own command timeout,
:class:`kick_ros.actuator.command_timeout.CommandTimeout`), or
:class:`kick_ros.hardware.timed_command.TimedCommand` (that, and the monitor's timed plan
executed by the actuator clock, as ``sim_node`` executes it). Anything with
``torque(now_s)`` and ``timed_out`` (optionally ``timeout_reason``, a
:class:`BridgeFault` value, and ``timeout_detail``) can stand there.
"""
from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field
from enum import Enum
from typing import Any, Callable, Mapping, Protocol, Sequence

from ..core.errors import FrameError, HardwareError
from ..actuator.command_timeout import CommandTimeout
from .motors import HardwareConfig, MotorConfig
from .protocol import (COMMAND_LENGTH, ENTER_MOTOR_MODE, EXIT_MOTOR_MODE, SET_ZERO,
                       decode_reply, encode_torque_command)
from .sensors import decode_rail, decode_toe_force

__all__ = ["BridgeCore", "BridgeFault", "CommandSource", "HeldCommand", "MotorStatus"]

ZERO3 = (0.0, 0.0, 0.0)
#: Most frames read per bus in one control period (3 replies + 2 sensor frames + 3 own
#: echoes make a period's worth on a shared bus).
MAX_FRAMES_PER_DRAIN = 64


class CommandSource(Protocol):
    """What the bridge applies in each control period.

    ``torque(now_s)`` returns the joint torques ``[ankle, knee, hip]`` in N m for the
    period starting at ``now_s`` (steady clock, s); ``timed_out`` becomes true when the
    source has dropped its command for lack of input (the bridge then faults: zeros, exit
    motor mode).
    """

    timed_out: bool

    def torque(self, now_s: float) -> Sequence[float]:
        ...


class HeldCommand:
    """The latest valid command held until the next, dropped after ``timeout_s`` of
    silence (:class:`~kick_ros.actuator.command_timeout.CommandTimeout`, the semantics of
    sim_node's ``command_timeout_s``). Thread-safe: commands come from the executor, the
    torque is read by the control thread.

    Args:
        timeout_s: silence after which a held non-zero command is dropped, s (0 = never).
    """

    def __init__(self, timeout_s: float) -> None:
        self._timeout = CommandTimeout(timeout_s)
        self._tau: tuple[float, float, float] = ZERO3
        self._lock = threading.Lock()

    @property
    def timeout_s(self) -> float:
        """The command timeout, s."""
        return self._timeout.timeout_s

    @property
    def timeouts(self) -> int:
        """How many times the timeout has dropped a command."""
        return self._timeout.timeouts

    @property
    def timed_out(self) -> bool:
        """The last command was dropped for silence (until the next command)."""
        return self._timeout.tripped

    def on_command(self, tau: Sequence[float], now_s: float) -> None:
        """A valid command ``[ankle, knee, hip]`` (N m) arrived at ``now_s``."""
        t = (float(tau[0]), float(tau[1]), float(tau[2]))
        with self._lock:
            self._tau = t
            self._timeout.command(t, now_s)

    def clear(self) -> None:
        """Zero torque held, nothing to time out (activation)."""
        with self._lock:
            self._tau = ZERO3
            self._timeout.clear()

    def torque(self, now_s: float) -> tuple[float, float, float]:
        """The torque to apply now (zero once the timeout has dropped the command)."""
        with self._lock:
            if self._timeout.tick(now_s):
                self._tau = ZERO3
            return self._tau


class BridgeFault(str, Enum):
    """Why the bridge stopped the motors (the value is what diagnostics say)."""

    MOTOR_SILENT = "motor not answering"
    COMMAND_TIMEOUT = "command timeout"
    HEARTBEAT_TIMEOUT = "heartbeat timeout"
    CONTROL_STALL = "control loop stall"
    ESTOP = "e-stop"
    BUS_ERROR = "bus error"
    BAD_COMMAND = "bad command"


@dataclass
class MotorStatus:
    """What the bridge knows of one motor (joint side: rad, rad/s, N m)."""

    config: MotorConfig
    in_motor_mode: bool = False
    replies: int = 0
    commands: int = 0
    clamped: int = 0
    saturated_replies: int = 0
    last_reply_s: float | None = None
    #: steady time of the oldest command sent since its last reply (None: none unanswered)
    awaiting_since_s: float | None = None
    position: float = math.nan
    velocity: float = math.nan
    torque: float = math.nan
    command_nm: float = 0.0

    def values(self, now_s: float) -> dict[str, Any]:
        """Diagnostic values (units in the keys)."""
        age = None if self.last_reply_s is None else (now_s - self.last_reply_s) * 1e3
        return {"joint": self.config.joint, "can_id": self.config.can_id,
                "bus": f"{self.config.bus.interface}:{self.config.bus.channel}",
                "motor_mode": self.in_motor_mode, "replies": self.replies,
                "commands": self.commands, "last_reply_age_ms": age,
                "position_rad": self.position, "velocity_radps": self.velocity,
                "torque_nm": self.torque, "command_nm": self.command_nm,
                "clamped_commands": self.clamped, "saturated_replies": self.saturated_replies}


@dataclass
class SensorReading:
    """The latest frame of a sensor: two values and the steady time it came, s."""

    a: float
    b: float
    t_s: float


@dataclass
class _Counters:
    rejected: dict[str, int] = field(default_factory=dict)
    echoes: int = 0
    backlogs: int = 0

    def reject(self, reason: str) -> None:
        self.rejected[reason] = self.rejected.get(reason, 0) + 1


class BridgeCore:
    """The bridge's logic (see the module docstring).

    Args:
        config: the motors.
        buses: open python-can buses by ``BusConfig.key()`` (every motor's, and the
            default bus, which carries the sensors).
        source: the command source of every period.
        reply_timeout_s: a motor in motor mode whose last reply is older than this is a
            fault, s.
        rail_can_id: id of the rail encoder's frames (None: the rail comes from elsewhere).
        toe_force_can_id: id of the toe force sensor's frames (None: from elsewhere).
        clock: steady time, s.
        sleep: waits that long on ``clock`` (activation's polling), s.
        on_frame_rejected: called with (reason, detail) for each rejected frame (logging).
    """

    def __init__(self, config: HardwareConfig, buses: Mapping[tuple[str, str], Any], *,
                 source: CommandSource, reply_timeout_s: float = 0.02,
                 rail_can_id: int | None = None, toe_force_can_id: int | None = None,
                 clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep,
                 on_frame_rejected: Callable[[str, str], None] | None = None) -> None:
        self.config = config
        self.buses = dict(buses)
        self.source = source
        self.reply_timeout_s = float(reply_timeout_s)
        self.rail_can_id = rail_can_id
        self.toe_force_can_id = toe_force_can_id
        self._clock = clock
        self._sleep = sleep
        self._on_rejected = on_frame_rejected
        self.motors = [MotorStatus(m) for m in config.motors]
        self._by_id = {m.can_id: s for m, s in zip(config.motors, self.motors)}
        self.counters = _Counters()
        self.rail: SensorReading | None = None
        self.toe_force: SensorReading | None = None
        self.active = False
        self.fault: tuple[BridgeFault, str] | None = None
        self.periods = 0
        self.applied: tuple[float, float, float] = ZERO3
        self._lock = threading.RLock()

    # ------------------------------------------------------------------ frames
    def _bus(self, m: MotorConfig) -> Any:
        return self.buses[m.bus.key()]

    def _send(self, m: MotorConfig, data: bytes) -> None:
        import can

        self._bus(m).send(can.Message(arbitration_id=m.can_id, data=data, is_extended_id=False))

    def _reject(self, reason: str, detail: str) -> None:
        self.counters.reject(reason)
        if self._on_rejected is not None:
            self._on_rejected(reason, detail)

    def drain(self, max_frames: int = MAX_FRAMES_PER_DRAIN) -> int:
        """Read the frames waiting on every bus, at most ``max_frames`` per bus (a backlog
        must not keep a control period from sending: the rest waits for the next period,
        and each period a bus was left with frames counts as a ``backlog``); returns how
        many were read."""
        n = 0
        for bus in self.buses.values():
            for _ in range(max_frames):
                msg = bus.recv(timeout=0.0)
                if msg is None:
                    break
                n += 1
                self.handle(msg, self._clock())
            else:
                self.counters.backlogs += 1
        return n

    def handle(self, msg: Any, now_s: float) -> None:
        """One received frame: a motor's reply, a sensor's reading, or counted and dropped."""
        ident, data = int(msg.arbitration_id), bytes(msg.data)
        if getattr(msg, "is_error_frame", False):
            self._reject("error frame", f"error frame on id {ident:#x}")
            return
        if getattr(msg, "is_remote_frame", False):
            self._reject("remote frame", f"remote frame on id {ident:#x}")
            return
        if ident == self.config.master_id:
            if not data:
                self._reject("malformed reply", "empty reply")
                return
            status = self._by_id.get(data[0])
            if status is None:
                self._reject("unknown motor", f"reply from motor id {data[0]}, not configured")
                return
            try:
                reply = decode_reply(data, status.config.ranges)
            except FrameError as exc:
                self._reject("malformed reply", f"motor {status.config.joint}: {exc}")
                return
            m = status.config
            status.replies += 1
            status.last_reply_s = now_s
            status.awaiting_since_s = None
            status.saturated_replies += int(reply.saturated)
            status.position = m.joint_position(reply.position)
            status.velocity = m.joint_velocity(reply.velocity)
            status.torque = m.joint_torque(reply.torque)
            return
        if ident in self._by_id and len(data) == COMMAND_LENGTH:
            self.counters.echoes += 1  # a command frame: our own, heard back on a shared bus
            return
        if ident == self.rail_can_id:
            try:
                y, dy = decode_rail(data)
            except FrameError as exc:
                self._reject("malformed sensor frame", str(exc))
                return
            self.rail = SensorReading(y, dy, now_s)
            return
        if ident == self.toe_force_can_id:
            try:
                fx, fy = decode_toe_force(data)
            except FrameError as exc:
                self._reject("malformed sensor frame", str(exc))
                return
            self.toe_force = SensorReading(fx, fy, now_s)
            return
        self._reject("unexpected id", f"frame on id {ident:#x} ({len(data)} bytes)")

    # ------------------------------------------------------------------ up and down
    def activate(self, *, timeout_s: float = 1.0, set_zero: bool = False,
                 poll_s: float = 0.0005) -> None:
        """Enter motor mode on every motor and wait for each to answer; HardwareError (and
        every motor sent exit motor mode) if one does not within ``timeout_s``."""
        with self._lock:
            self.fault = None
            self.active = False
            self.drain()
            t0 = self._clock()
            for s in self.motors:
                s.last_reply_s = None
                s.awaiting_since_s = None
                s.in_motor_mode = False
            try:
                for s in self.motors:
                    if set_zero:
                        self._send(s.config, SET_ZERO)
                    self._send(s.config, ENTER_MOTOR_MODE)
            except Exception as exc:  # python-can raises CanError and OSError subclasses
                self._exit_all()
                raise HardwareError(f"cannot send on the CAN bus: {exc}") from None
            deadline = t0 + float(timeout_s)
            while True:
                self.drain()
                missing = [s for s in self.motors if s.last_reply_s is None or
                           s.last_reply_s < t0]
                if not missing or self._clock() > deadline:
                    break
                self._sleep(poll_s)
            if missing:
                self._exit_all()
                names = ", ".join(f"{s.config.joint} (id {s.config.can_id} on "
                                  f"{s.config.bus.channel})" for s in missing)
                raise HardwareError(f"no reply to enter motor mode within {timeout_s:g} s "
                                    f"from: {names}; every motor sent exit motor mode")
            for s in self.motors:
                s.in_motor_mode = True
            clear = getattr(self.source, "clear", None)
            if clear is not None:
                clear()
            self.applied = ZERO3
            self.active = True

    def deactivate(self) -> None:
        """Zero torque, then exit motor mode (no fault)."""
        with self._lock:
            self._stop()

    def estop(self, detail: str = "e-stop requested") -> None:
        """Zero torque, exit motor mode, latch an e-stop fault."""
        with self._lock:
            self._stop(BridgeFault.ESTOP, detail)

    def _exit_all(self) -> None:
        for s in self.motors:
            try:
                self._send(s.config, EXIT_MOTOR_MODE)
            except Exception:  # a dead bus: nothing more can be sent on it
                pass
            s.in_motor_mode = False

    def _stop(self, reason: BridgeFault | None = None, detail: str = "",
              silent: Sequence[MotorStatus] = ()) -> None:
        for s in self.motors:
            if s in silent or not s.in_motor_mode:
                continue
            try:
                self._send(s.config, self._command(s, 0.0))
            except Exception:
                pass
        self._exit_all()
        self.active = False
        self.applied = ZERO3
        if reason is not None and self.fault is None:
            self.fault = (reason, detail)

    # ------------------------------------------------------------------ one period
    def _command(self, s: MotorStatus, tau: float) -> bytes:
        m = s.config
        limited = m.clamp(tau)
        if limited != tau:
            s.clamped += 1
        s.command_nm = limited
        return encode_torque_command(m.motor_torque(limited), m.ranges)

    def step(self, now_s: float | None = None) -> bool:
        """One control period (see the module docstring); True if commands were sent."""
        with self._lock:
            self.drain()
            now = self._clock() if now_s is None else float(now_s)
            if not self.active:
                return False
            # silent: a command unanswered for longer than the timeout (the bridge's own
            # stalls, when it sends nothing, are not the motors' silence)
            silent = [s for s in self.motors if s.last_reply_s is None
                      or (s.awaiting_since_s is not None
                          and now - s.awaiting_since_s > self.reply_timeout_s)]
            if silent:
                names = ", ".join(f"{s.config.joint} (id {s.config.can_id})" for s in silent)
                self._stop(BridgeFault.MOTOR_SILENT, f"no reply to a command for more than "
                           f"{self.reply_timeout_s * 1e3:g} ms from {names}", silent=silent)
                return False
            tau = self.source.torque(now)
            if self.source.timed_out:
                reason = BridgeFault(getattr(self.source, "timeout_reason",
                                             BridgeFault.COMMAND_TIMEOUT.value))
                detail = getattr(self.source, "timeout_detail", None) or (
                    f"no command for more than {getattr(self.source, 'timeout_s', 0.0) * 1e3:g}"
                    " ms")
                self._stop(reason, detail)
                return False
            try:
                values = [float(v) for v in tau]
            except (TypeError, ValueError):
                values = []
            if len(values) != 3 or not all(math.isfinite(v) for v in values):
                self._stop(BridgeFault.BAD_COMMAND, f"source gave {tau!r}")
                return False
            try:
                for s, t in zip(self.motors, values):
                    self._send(s.config, self._command(s, t))
                    s.commands += 1
                    if s.awaiting_since_s is None:
                        s.awaiting_since_s = self._clock()
            except Exception as exc:
                self._stop(BridgeFault.BUS_ERROR, f"send failed: {exc}")
                return False
            self.applied = (self.motors[0].command_nm, self.motors[1].command_nm,
                            self.motors[2].command_nm)
            self.periods += 1
            return True

    # ------------------------------------------------------------------ state
    def joint_state(self) -> tuple[list[float], list[float], list[float]] | None:
        """``(angles rad, rates rad/s, torques N m)`` of ankle, knee, hip from the motors'
        latest replies; None until every motor has replied."""
        if any(s.replies == 0 for s in self.motors):
            return None
        return ([s.position for s in self.motors], [s.velocity for s in self.motors],
                [s.torque for s in self.motors])

    def close(self) -> None:
        """Stop the motors (no fault) and shut the buses down."""
        with self._lock:
            if any(s.in_motor_mode for s in self.motors):
                self._stop()
            for bus in self.buses.values():
                try:
                    bus.shutdown()
                except Exception:
                    pass
            self.buses = {}
