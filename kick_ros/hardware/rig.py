"""The emulated rig: the leg's dynamics behind emulated MIT-mode motors on a CAN bus.

Stands where the physical leg and its drivers would, for tests and users without
hardware. Each emulated motor speaks the protocol of :mod:`kick_ros.hardware.protocol`:
it answers ``enter`` / ``exit motor mode`` and ``set zero`` with a status reply, and each
command with a reply carrying its position, velocity and torque, all quantised as on the
wire; in motor mode it applies ``kp (p_des - p) + kd (v_des - v) + t_ff`` (clamped to its
torque range) and drops to zero torque when no command has come for ``motor_timeout_s``
(the drivers' own CAN timeout). The rail encoder and the toe force sensor send their
frames (:mod:`kick_ros.hardware.sensors`) at ``sensor_rate_hz``.

The leg is :class:`kick_ros.core.simulate.LegStepper` (the core's model, contact events
inside every slice) advanced on the wall clock: each group of frames that falls due is
applied at the time the first of them is due, the leg advanced to it with the torques
held until then. The leg rests in its initial posture, toe on the wall (a fixture, on a
real bench), until the first command whose torque code is not the zero code; that
instant is t = 0 of the kick. After ``horizon_s`` the leg stands still (caught).

CAN latency: every frame, either way, takes ``can_latency_s`` longer to arrive than the
bus itself takes (commands act that much later, replies and sensor frames carry the
state of that much earlier). The rig's own truth (take-off time and velocity from its
1 kHz samples through :class:`kick_ros.core.takeoff_detector.TakeoffDetector`, the joint torques it
applied from kick time 0, each with the kick time it took effect, how late it ran) is in
:meth:`EmulatedRig.summary`.

Run as a process: ``python -m kick_ros.hardware.rig`` (console script ``emulated_rig``),
see :func:`main`.
"""
from __future__ import annotations

import argparse
import gc
import heapq
import itertools
import json
import math
import signal
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from ..core.errors import FrameError, HardwareConfigError, KickError
from ..core.params import RobotParams
from ..nodes import gc_policy
from .canbus import LOOPBACK_INTERFACE
from .motors import HardwareConfig, MotorConfig
from .protocol import (COMMAND_LENGTH, Command, Special, decode_command, encode_reply,
                       float_to_uint, special_frame)
from .sensors import encode_rail, encode_toe_force

__all__ = ["DEFAULT_RAIL_CAN_ID", "DEFAULT_TOE_FORCE_CAN_ID", "EmulatedMotor", "EmulatedRig",
           "main"]

DEFAULT_RAIL_CAN_ID = 0x10
DEFAULT_TOE_FORCE_CAN_ID = 0x11


#: SCHED_FIFO priority of the rig's thread: above the bridge's control loop (50), as the
#: drivers it stands for run on their own hardware.
RIG_PRIORITY = 60
#: A garbage collection runs only when the next event is at least this far away, s.
GC_SLACK_S = 3e-4

@dataclass
class EmulatedMotor:
    """One emulated driver (motor side: the protocol's units)."""

    config: MotorConfig
    in_motor_mode: bool = False
    command: Command | None = None
    last_command_s: float = -math.inf
    commands: int = 0
    timeouts: int = 0
    zero_offset_motor: float = 0.0  # what ``set zero`` subtracted, motor units

    def torque(self, p: float, v: float, now_s: float, timeout_s: float) -> float:
        """The torque it applies now (motor side, N m)."""
        if not self.in_motor_mode or self.command is None:
            return 0.0
        if timeout_s > 0.0 and now_s - self.last_command_s > timeout_s:
            self.command = None
            self.timeouts += 1
            return 0.0
        return self.command.torque(p, v, self.config.ranges.t_max)


class EmulatedRig:
    """The leg behind emulated motors (see the module docstring).

    Args:
        config: the motors (the same description the bridge reads).
        bus: an open python-can bus.
        phi0: initial absolute body angles phi_1..phi_3, rad.
        params: the leg (default: the paper's).
        can_latency_s: extra one-way delay of every frame, s.
        can_jitter_s: and a further delay drawn uniformly from [0, can_jitter_s] per frame
            (seeded; frames of one id keep their order, as on a CAN bus), s.
        seed: seed of the jitter.
        motor_timeout_s: the drivers' own command timeout, s (0 = none).
        sensor_rate_hz: rate of the rail encoder's and the force sensor's frames.
        rail_can_id, toe_force_can_id: their ids (None: not emulated).
        horizon_s: kick time after which the leg stands still, s.
        clock: the time base of the frames' timestamps (python-can stamps received frames
            with ``time.time()``), s.
        use_frame_timestamps: time a command from its receive timestamp (else from the
            time it is read: a virtual clock in tests).
    """

    def __init__(self, config: HardwareConfig, bus: Any, *, phi0: Sequence[float],
                 params: RobotParams | None = None, can_latency_s: float = 0.0,
                 can_jitter_s: float = 0.0, seed: int = 1,
                 motor_timeout_s: float = 0.05, sensor_rate_hz: float = 1000.0,
                 rail_can_id: int | None = DEFAULT_RAIL_CAN_ID,
                 toe_force_can_id: int | None = DEFAULT_TOE_FORCE_CAN_ID,
                 horizon_s: float = 0.3, clock: Callable[[], float] = time.time,
                 use_frame_timestamps: bool = True) -> None:
        from ..core.simulate import LegStepper  # compiled kernels: import on use
        from ..core.takeoff_detector import TakeoffDetector

        for name, value in (("can_latency_s", can_latency_s), ("can_jitter_s", can_jitter_s)):
            if not (math.isfinite(value) and value >= 0.0):
                raise HardwareConfigError(f"{name}: must be >= 0, got {value}")
        self.config = config
        self.bus = bus
        self.params = params or RobotParams()
        self.stepper = LegStepper(self.params, phi0)
        _warm_up(LegStepper(self.params, phi0))
        # per leg state: (theta, dtheta, y4, dy4) and the toe force, computed once
        self._joints: tuple[tuple[float, float, float], tuple[float, float, float], float,
                            float] | None = None
        self._toe_force: tuple[float, float] | None = None
        self.detector = TakeoffDetector(self.params)
        self.latency = float(can_latency_s)
        self.jitter = float(can_jitter_s)
        self._rng = np.random.default_rng(seed)
        self._last_due: dict[int, float] = {}
        self.motor_timeout_s = float(motor_timeout_s)
        self.sensor_period = 1.0 / float(sensor_rate_hz)
        self.rail_can_id = rail_can_id
        self.toe_force_can_id = toe_force_can_id
        self.horizon_s = float(horizon_s)
        self._clock = clock
        self._use_stamps = bool(use_frame_timestamps)
        self.motors = {m.can_id: EmulatedMotor(m) for m in config.motors}
        self._order = [self.motors[m.can_id] for m in config.motors]
        self._index = {id(m): i for i, m in enumerate(self._order)}
        self._zero_codes = {m.can_id: float_to_uint(0.0, -m.ranges.t_max, m.ranges.t_max, 12)
                            for m in config.motors}
        self._events: list[tuple[float, int, str, Any]] = []
        self._seq = itertools.count()
        self.t0: float | None = None  # clock time of the kick's t = 0
        self.t_leg = 0.0              # kick time of the leg's state, s
        self._tau_joint = (0.0, 0.0, 0.0)
        self._next_sample_k = 0
        self.max_lag_s = 0.0
        self.late_frames = 0
        self.frames_in = 0
        self.frames_out = 0
        self.ignored: dict[str, int] = {}
        self.applied: list[tuple[float, float, float, float]] = []  # (t, tau ankle, knee, hip)
        self._schedule(clock(), "sensors", None)

    # ------------------------------------------------------------------ events
    def _schedule(self, t: float, kind: str, payload: Any) -> None:
        heapq.heappush(self._events, (t, next(self._seq), kind, payload))

    def _delay(self, ident: int, t: float) -> float:
        """When a frame of ``ident`` sent at ``t`` arrives: latency, jitter, in order."""
        due = t + self.latency + (self.jitter * float(self._rng.random()) if self.jitter else 0.0)
        due = max(due, self._last_due.get(ident, -math.inf))
        self._last_due[ident] = due
        return due

    def next_due(self) -> float:
        """Steady time of the next event."""
        return self._events[0][0] if self._events else math.inf

    def receive(self, msg: Any, now_s: float) -> None:
        """A frame read from the bus at ``now_s``: a command for one of the motors is
        delivered ``can_latency_s`` after it arrived (its receive timestamp, so that the
        rig's own delay in reading it does not move it in time); anything else (own
        replies and sensor frames heard back, other ids) is ignored and counted."""
        self.frames_in += 1
        ident, data = int(msg.arbitration_id), bytes(msg.data)
        if ident in self.motors and len(data) == COMMAND_LENGTH:
            arrived = float(getattr(msg, "timestamp", 0.0) or 0.0) if self._use_stamps else 0.0
            arrived = arrived if 0.0 < arrived <= now_s else now_s
            due = self._delay(ident, arrived)
            if self.t0 is not None and due < self.t0 + self.t_leg:
                self.late_frames += 1  # the leg already went past it: applied now
            self._schedule(due, "deliver", (ident, data))
        else:
            kind = ("echo" if ident in (self.config.master_id, self.rail_can_id,
                                        self.toe_force_can_id) else "unexpected id")
            if ident in self.motors:
                kind = "malformed command"
            self.ignored[kind] = self.ignored.get(kind, 0) + 1

    def process(self, now_s: float) -> int:
        """Apply every event due by ``now_s``, as one group at the first one's time."""
        if not self._events or self._events[0][0] > now_s:
            return 0
        t_group = self._events[0][0]
        self.max_lag_s = max(self.max_lag_s, now_s - t_group)
        self._advance_to(t_group)
        n = 0
        while self._events and self._events[0][0] <= now_s:
            _t, _s, kind, payload = heapq.heappop(self._events)
            n += 1
            if kind == "deliver":
                self._deliver(*payload, t_group)
            elif kind == "send":
                self._send(*payload)
            elif kind == "sensors":
                self._sensors(t_group)
                self._schedule(max(_t + self.sensor_period, now_s - self.sensor_period),
                               "sensors", None)
        self._update_torque(t_group)
        return n

    # ------------------------------------------------------------------ the leg
    def _kick_time(self, t_steady: float) -> float:
        return 0.0 if self.t0 is None else min(t_steady - self.t0, self.horizon_s)

    def _advance_to(self, t_steady: float) -> None:
        t = self._kick_time(t_steady)
        # 1 kHz samples on the kick's own grid, for the rig's take-off truth
        while self.t0 is not None and self._next_sample_k * 1e-3 <= t:
            tk = self._next_sample_k * 1e-3
            if tk > self.t_leg + 1e-12:
                self.stepper.advance(tk - self.t_leg, self._tau_joint)
                self.t_leg, self._joints, self._toe_force = tk, None, None
            self._sample(tk)
            self._next_sample_k += 1
        if t > self.t_leg + 1e-9:
            self.stepper.advance(t - self.t_leg, self._tau_joint)
            self.t_leg, self._joints, self._toe_force = t, None, None

    def _sample(self, t: float) -> None:
        if self.detector.result is not None:
            return
        # dG_y/dt from the leg's own state: what add_sample computes from the joint state
        self.detector.add_velocity_sample(t, self.stepper.cog_velocity_y, self._toe()[1])

    def _joint_state(self) -> tuple[tuple[float, float, float], tuple[float, float, float],
                                    float, float]:
        """(theta, dtheta, y4, dy4) of the leg now, computed once per leg state: the
        stepper's ``joint_positions`` and ``joint_velocities`` (model.md: theta = (phi1 -
        phi2, phi2 - phi3, phi3)) in plain floats, the same arithmetic without numpy's
        per-call cost (this runs several times a millisecond)."""
        if self._joints is None:
            y4, p1, p2, p3, dy4, w1, w2, w3 = self.stepper.state[:8].tolist()
            self._joints = ((p1 - p2, p2 - p3, p3), (w1 - w2, w2 - w3, w3), y4, dy4)
        return self._joints

    def _toe(self) -> tuple[float, float]:
        """The wall's force on the toe (f_T, f_N) now, N, computed once per leg state."""
        if self._toe_force is None:
            self._toe_force = self.stepper.toe_force
        return self._toe_force

    def _motor_state(self, m: EmulatedMotor) -> tuple[float, float]:
        theta, dtheta, _, _ = self._joint_state()
        i = self._index[id(m)]
        c = m.config
        return c.motor_position(theta[i]) - m.zero_offset_motor, c.motor_velocity(dtheta[i])

    def _update_torque(self, t_steady: float) -> None:
        tau = []
        for m in self._order:
            p, v = self._motor_state(m)
            tau.append(m.config.joint_torque(m.torque(p, v, t_steady, self.motor_timeout_s)))
        tau_t = (tau[0], tau[1], tau[2])
        if tau_t != self._tau_joint:
            self._tau_joint = tau_t
            if self.t0 is not None:
                self.applied.append((self.t_leg, *tau_t))

    def _deliver(self, ident: int, data: bytes, t_steady: float) -> None:
        m = self.motors[ident]
        c = m.config
        special = special_frame(data)
        if special is Special.ENTER:
            m.in_motor_mode = True
        elif special is Special.EXIT:
            m.in_motor_mode = False
            m.command = None
        elif special is Special.ZERO:
            p, _ = self._motor_state(m)
            m.zero_offset_motor += p
        else:
            try:
                cmd = decode_command(data, c.ranges)
            except FrameError:
                self.ignored["malformed command"] = self.ignored.get("malformed command", 0) + 1
                return
            if not m.in_motor_mode:
                self.ignored["command outside motor mode"] = \
                    self.ignored.get("command outside motor mode", 0) + 1
            else:
                m.command, m.last_command_s = cmd, t_steady
                m.commands += 1
                if self.t0 is None and (data[6] & 0xF) << 8 | data[7] != self._zero_codes[ident]:
                    self.t0 = t_steady  # the kick starts: the leg leaves its fixture
        p, v = self._motor_state(m)
        t = m.torque(p, v, t_steady, self.motor_timeout_s)
        reply = encode_reply(ident, position=p, velocity=v, torque=t, ranges=c.ranges)
        self._schedule(self._delay(-ident, t_steady), "send", (self.config.master_id, reply))

    def _sensors(self, t_steady: float) -> None:
        _, _, rail, drail = self._joint_state()
        f_t, f_n = self._toe()
        if self.rail_can_id is not None:
            self._schedule(self._delay(-1000 - self.rail_can_id, t_steady), "send",
                           (self.rail_can_id, encode_rail(rail, drail)))
        if self.toe_force_can_id is not None:
            self._schedule(self._delay(-1000 - self.toe_force_can_id, t_steady), "send",
                           (self.toe_force_can_id, encode_toe_force(f_t, f_n)))

    def _send(self, ident: int, data: bytes) -> None:
        import can

        self.bus.send(can.Message(arbitration_id=ident, data=data, is_extended_id=False))
        self.frames_out += 1

    # ------------------------------------------------------------------ loop
    def run(self, stop: threading.Event, *, until: Callable[[], bool] = lambda: False) -> None:
        """Serve the bus until ``stop`` is set or ``until()`` is true."""
        while not stop.is_set() and not until():
            now = self._clock()
            wait = min(max(self.next_due() - now, 0.0), 0.05)
            msg = self.bus.recv(timeout=wait) if wait > 0.0 else self.bus.recv(timeout=0.0)
            for _ in range(64):  # a backlog must not keep the due events waiting
                if msg is None:
                    break
                self.receive(msg, self._clock())
                msg = self.bus.recv(timeout=0.0)
            else:
                if msg is not None:
                    self.receive(msg, self._clock())
            self.process(self._clock())
            if gc_policy.manual() and self.next_due() - self._clock() > GC_SLACK_S:
                gc_policy.collect_if_due()

    def summary(self) -> dict[str, Any]:
        """What the rig did (JSON-ready)."""
        r = self.detector.result
        return {
            "kick_started": self.t0 is not None,
            "kick_time_s": self.t_leg,
            "takeoff_velocity": None if r is None else r.velocity,
            "takeoff_time": None if r is None else r.takeoff_time,
            "can_latency_s": self.latency,
            "can_jitter_s": self.jitter,
            "motor_timeout_s": self.motor_timeout_s,
            "motor_timeouts": {m.config.joint: m.timeouts for m in self._order},
            "commands": {m.config.joint: m.commands for m in self._order},
            "frames_in": self.frames_in, "frames_out": self.frames_out,
            "ignored": dict(self.ignored),
            "max_lag_ms": self.max_lag_s * 1e3,
            "late_frames": self.late_frames,
            "contacts": int(self.stepper.contacts),
            "cog_velocity_y": self.stepper.cog_velocity_y,
            "applied_torques": [list(a) for a in self.applied],
        }


def _warm_up(stepper: Any) -> None:
    """Load every compiled function the rig's path uses (0.1-2 s from numba's cache) before
    the first frame, not inside the kick (as sim_node's warm-up does)."""
    stepper.advance(1e-4, (0.0, 0.0, 0.0))
    stepper.advance(1e-4, (-5.0, 0.0, 0.0))  # presses the toe into the wall: contact kernels
    _ = (stepper.toe_force, stepper.joint_positions(), stepper.joint_velocities(),
         stepper.cog_velocity_y)


# ---------------------------------------------------------------------------- process
def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="emulated_rig", description="The emulated leg behind "
                                "emulated MIT-mode motors on a CAN bus (kick_ros).")
    p.add_argument("--motors", type=Path, default=None, metavar="FILE",
                   help="motor description (default: the package's config/motors.yaml)")
    p.add_argument("--plan", type=Path, default=None, metavar="FILE",
                   help="take the initial posture from this plan's phi0")
    p.add_argument("--phi0", type=float, nargs=3, default=None, metavar="RAD",
                   help="initial absolute angles phi_1..phi_3 (default 1.2 -0.6 0.6)")
    p.add_argument("--interface", default=LOOPBACK_INTERFACE,
                   help=f"python-can interface (default {LOOPBACK_INTERFACE}: "
                        "kick_ros.hardware.loopback_bus, a directory as its channel)")
    p.add_argument("--channel", default=None,
                   help="its channel: the bus directory for kick_loopback (required), the "
                        "group for udp_multicast (default 239.74.163.2)")
    p.add_argument("--port", type=int, default=0, help="udp_multicast port (0 = default)")
    p.add_argument("--can-latency-ms", type=float, default=0.0, metavar="L",
                   help="extra one-way delay of every frame, ms (default 0)")
    p.add_argument("--can-jitter-ms", type=float, default=0.0, metavar="J",
                   help="and a further uniform random delay in [0, J] per frame, ms (default 0)")
    p.add_argument("--seed", type=int, default=1, help="seed of the jitter (default 1)")
    p.add_argument("--motor-timeout-ms", type=float, default=50.0, metavar="T",
                   help="the drivers' own command timeout, ms (0 = none; default 50)")
    p.add_argument("--sensor-rate-hz", type=float, default=1000.0, metavar="HZ",
                   help="rate of the rail encoder's and the toe force sensor's frames "
                        "(default 1000)")
    p.add_argument("--rail-can-id", type=int, default=DEFAULT_RAIL_CAN_ID)
    p.add_argument("--toe-force-can-id", type=int, default=DEFAULT_TOE_FORCE_CAN_ID)
    p.add_argument("--horizon", type=float, default=0.3, metavar="S",
                   help="kick time after which the leg stands still (default 0.3 s)")
    p.add_argument("--summary", type=Path, default=None, metavar="FILE",
                   help="write the rig's summary (JSON) here on exit")
    p.add_argument("--priority", type=int, default=RIG_PRIORITY, metavar="P",
                   help="SCHED_FIFO priority of the rig's thread, 1-99, 0 = normal scheduling "
                        f"(default {RIG_PRIORITY}: the drivers are hardware, they never wait "
                        "for the machine; refused without CAP_SYS_NICE: a warning)")
    p.add_argument("--duration", type=float, default=0.0, metavar="S",
                   help="exit after this wall time (0 = at SIGINT/SIGTERM)")
    return p


def _interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt


def main(argv: Sequence[str] | None = None) -> int:
    """``emulated_rig [options]``: serve the bus until SIGINT/SIGTERM, then write the
    summary. Bad input: one line on stderr, exit 2."""
    from ..core.plan import load_plan
    from .canbus import DEFAULT_MULTICAST_GROUP, open_bus
    from .motors import BusConfig, default_motors_file, load_motors

    args = _parser().parse_args(argv)
    try:
        if args.can_latency_ms < 0 or not math.isfinite(args.can_latency_ms):
            raise HardwareConfigError(f"--can-latency-ms: must be >= 0, got {args.can_latency_ms}")
        if args.can_jitter_ms < 0 or not math.isfinite(args.can_jitter_ms):
            raise HardwareConfigError(f"--can-jitter-ms: must be >= 0, got {args.can_jitter_ms}")
        if args.motor_timeout_ms < 0 or not math.isfinite(args.motor_timeout_ms):
            raise HardwareConfigError(f"--motor-timeout-ms: must be >= 0, got "
                                      f"{args.motor_timeout_ms}")
        if not (math.isfinite(args.sensor_rate_hz) and 1.0 <= args.sensor_rate_hz <= 1e5):
            raise HardwareConfigError(f"--sensor-rate-hz: must be in [1, 100000], got "
                                      f"{args.sensor_rate_hz}")
        if not 0 <= args.priority <= 99:
            raise HardwareConfigError(f"--priority: {args.priority} is outside [0, 99]")
        if not 0 <= args.port <= 65535:
            raise HardwareConfigError(f"--port: {args.port} is outside [0, 65535]")
        config = load_motors(args.motors or default_motors_file())
        phi0 = (load_plan(args.plan).phi0 if args.plan is not None else
                args.phi0 if args.phi0 is not None else [1.2, -0.6, 0.6])
        if args.interface == LOOPBACK_INTERFACE and not args.channel:
            raise HardwareConfigError(f"--channel: the {LOOPBACK_INTERFACE} bus needs a "
                                      "directory (the bridge is given the same one)")
        bus_cfg = BusConfig(args.interface, args.channel or DEFAULT_MULTICAST_GROUP)
        config = config.with_bus(bus_cfg)
    except KickError as exc:
        print(f"emulated_rig: error: {exc}", file=sys.stderr)
        return 2
    import can

    try:
        bus = open_bus(bus_cfg, port=args.port)
    except (can.CanError, ValueError, OSError) as exc:
        print(f"emulated_rig: error: cannot open the CAN bus {bus_cfg.interface}:"
              f"{bus_cfg.channel}: {exc}", file=sys.stderr)
        return 2
    # SIGINT too: a process started in the background inherits it ignored, and Python then
    # leaves it so (no KeyboardInterrupt, no summary)
    previous = signal.signal(signal.SIGTERM, _interrupt)
    previous_int = signal.signal(signal.SIGINT, _interrupt)
    rig = None
    try:
        rig = EmulatedRig(config, bus, phi0=phi0, can_latency_s=args.can_latency_ms * 1e-3,
                          can_jitter_s=args.can_jitter_ms * 1e-3, seed=args.seed,
                          motor_timeout_s=args.motor_timeout_ms * 1e-3,
                          sensor_rate_hz=args.sensor_rate_hz,
                          rail_can_id=args.rail_can_id, toe_force_can_id=args.toe_force_can_id,
                          horizon_s=args.horizon)
        from ..nodes.fifo_priority import take_fifo

        # no collection inside a frame's handling: between events only (run())
        gc.freeze()
        gc_policy.take_over()
        refused = take_fifo(args.priority)
        if refused:
            print(f"emulated_rig: warning: {refused}", file=sys.stderr, flush=True)
        print(f"emulated_rig: serving {bus_cfg.interface}:{bus_cfg.channel}"
              + (f" port {args.port}" if args.port else "")
              + f", CAN latency {args.can_latency_ms:g} ms, SCHED_FIFO "
              f"{0 if refused else args.priority}", flush=True)
        end = time.monotonic() + args.duration if args.duration > 0 else math.inf
        rig.run(threading.Event(), until=lambda: time.monotonic() > end)
    except KeyboardInterrupt:
        pass
    finally:
        signal.signal(signal.SIGTERM, previous)
        signal.signal(signal.SIGINT, previous_int)
        bus.shutdown()
        if rig is not None and args.summary is not None:
            tmp = args.summary.with_name(args.summary.name + ".tmp")
            tmp.write_text(json.dumps(rig.summary(), indent=2) + "\n")
            tmp.replace(args.summary)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
