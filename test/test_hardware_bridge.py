"""The bridge's logic against the emulated rig on python-can's virtual bus, on a virtual
clock (no sleeping, no DDS): activation, clamping, the command timeout, a motor that never
answers, a motor that stops mid-kick, malformed frames, and a whole kick through the
protocol compared with an independent offline computation of the quantised kick."""
from __future__ import annotations

import itertools
import math
from dataclasses import replace

import can
import numpy as np
import pytest

from kick_ros.core.errors import HardwareError
from kick_ros.core.plan import load_plan
from kick_ros.core.simulate import LegStepper
from kick_ros.core.takeoff_detector import TakeoffDetector
from kick_ros.core.zoh import period_mean_torques, simulate_zoh
from kick_ros.hardware.bridge import BridgeCore, BridgeFault, HeldCommand
from kick_ros.hardware.motors import BusConfig, HardwareConfig, load_motors
from kick_ros.hardware.protocol import EXIT_MOTOR_MODE, decode_command
from kick_ros.hardware.rig import EmulatedRig
from kick_ros.hardware.virtual_kick import virtual_kick

PLAN_CASE1 = "results/best_case1_J0.120.yaml"
PLAN_CASE2 = "results/best/push_J0.12/seed1/plan.yaml"
_n = itertools.count()


class Bench:
    """Bridge core + rig + a listener, one virtual bus, one virtual clock."""

    def __init__(self, *, rig_config: HardwareConfig | None = None, timeout_s: float = 0.05,
                 reply_timeout_s: float = 0.02) -> None:
        base = load_motors("config/motors.yaml")
        self.bus_cfg = BusConfig("virtual", f"test_bridge_{next(_n)}")
        self.cfg = base.with_bus(self.bus_cfg)
        self.t = [0.0]
        self.rig_bus = can.Bus(interface="virtual", channel=self.bus_cfg.channel)
        self.bridge_bus = can.Bus(interface="virtual", channel=self.bus_cfg.channel)
        self.spy = can.Bus(interface="virtual", channel=self.bus_cfg.channel)
        self.rig = EmulatedRig((rig_config or base).with_bus(self.bus_cfg), self.rig_bus,
                               phi0=[1.2, -0.6, 0.6], clock=lambda: self.t[0],
                               use_frame_timestamps=False)
        self.source = HeldCommand(timeout_s)
        self.core = BridgeCore(self.cfg, {self.bus_cfg.key(): self.bridge_bus},
                               source=self.source, reply_timeout_s=reply_timeout_s,
                               rail_can_id=0x10, toe_force_can_id=0x11,
                               clock=lambda: self.t[0], sleep=self.serve)
        self.sent: list[can.Message] = []

    def serve(self, dt: float) -> None:
        end = self.t[0] + dt
        while True:
            msg = self.rig_bus.recv(0.0)
            while msg is not None:
                self.rig.receive(msg, self.t[0])
                msg = self.rig_bus.recv(0.0)
            self.rig.process(self.t[0])
            if self.t[0] >= end - 1e-12:
                break
            self.t[0] = min(end, self.t[0] + 1e-4)
        msg = self.spy.recv(0.0)
        while msg is not None:
            if msg.arbitration_id in (1, 2, 3):
                self.sent.append(msg)
            msg = self.spy.recv(0.0)

    def period(self, tau=None) -> bool:
        if tau is not None:
            self.source.on_command(tau, self.t[0])
        sent = self.core.step(self.t[0])
        self.serve(1e-3)
        return sent

    def close(self) -> None:
        for b in (self.rig_bus, self.bridge_bus, self.spy):
            b.shutdown()


@pytest.fixture
def bench():
    b = Bench()
    yield b
    b.close()


def _last_to(sent, can_id):
    return [m for m in sent if m.arbitration_id == can_id]


def test_activation_brings_every_motor_up_and_states_come_back(bench):
    bench.core.activate(timeout_s=0.1)
    assert bench.core.active and all(m.in_motor_mode for m in bench.rig.motors.values())
    for _ in range(5):
        assert bench.period((0.0, 0.0, 0.0))
    theta, dtheta, tau = bench.core.joint_state()
    # model.md: theta_ankle = phi1 - phi2, theta_knee = phi2 - phi3, theta_hip = phi3
    assert theta == pytest.approx([1.8, -1.2, 0.6], abs=25 / 65535)
    assert bench.core.rail is not None and bench.core.toe_force is not None
    assert bench.core.counters.rejected == {}


def test_torque_is_clamped_to_the_limit_before_encoding(bench):
    bench.core.activate(timeout_s=0.1)
    bench.period((50.0, -50.0, 3.0))
    ankle, knee, hip = (bench.core.motors[i] for i in range(3))
    assert (ankle.command_nm, knee.command_nm, hip.command_nm) == (10.0, -10.0, 3.0)
    assert ankle.clamped == 1 and knee.clamped == 1 and hip.clamped == 0
    cmd = decode_command(_last_to(bench.sent, 1)[-1].data, bench.cfg.motors[0].ranges)
    assert 10.0 - 24 / 4095 <= cmd.t_ff <= 10.0  # the limit, not the driver's 12 N m


def test_a_motor_that_never_answers_refuses_activation():
    base = load_motors("config/motors.yaml")
    hip = replace(base.motors[2], can_id=9)  # the rig's hip listens elsewhere: id 3 is silent
    b = Bench(rig_config=HardwareConfig(base.bus, (base.motors[0], base.motors[1], hip)))
    try:
        with pytest.raises(HardwareError, match=r"hip \(id 3"):
            b.core.activate(timeout_s=0.05)
        b.serve(1e-3)
        assert not b.core.active
        assert not any(m.in_motor_mode for m in b.rig.motors.values())  # exit sent to all
        assert not b.period((1.0, 1.0, 1.0))  # nothing is commanded
    finally:
        b.close()


def test_a_motor_that_stops_mid_kick_zeros_the_others_and_latches(bench):
    bench.core.activate(timeout_s=0.1)
    for _ in range(20):
        bench.period((0.5, 0.2, 0.1))
    del bench.rig.motors[3]  # the hip's driver goes silent
    n0 = len(bench.sent)
    for _ in range(40):
        bench.period((0.5, 0.2, 0.1))
    assert bench.core.fault is not None and bench.core.fault[0] is BridgeFault.MOTOR_SILENT
    assert "hip (id 3)" in bench.core.fault[1] and "ankle" not in bench.core.fault[1]
    after = bench.sent[n0:]
    for can_id in (1, 2):
        frames = _last_to(after, can_id)
        assert bytes(frames[-1].data) == EXIT_MOTOR_MODE
        zero = decode_command(frames[-2].data, bench.cfg.motors[0].ranges)
        assert zero.t_ff == pytest.approx(-12 / 4095)  # the zero code, just before exit
    assert not bench.rig.motors[1].in_motor_mode and not bench.rig.motors[2].in_motor_mode
    # latched: later commands do nothing until a new activation
    assert not bench.period((0.5, 0.2, 0.1))
    assert bench.core.fault[0] is BridgeFault.MOTOR_SILENT


def test_command_timeout_zeros_then_exits_motor_mode():
    b = Bench(timeout_s=0.01)
    try:
        b.core.activate(timeout_s=0.1)
        b.period((1.0, 0.0, 0.0))
        steps = 0
        while b.core.fault is None and steps < 100:
            b.period()
            steps += 1
        assert b.core.fault[0] is BridgeFault.COMMAND_TIMEOUT
        # 10 ms of silence, seen on two consecutive ticks (CommandTimeout): 11-12 periods
        assert 10 <= steps <= 12
        frames = _last_to(b.sent, 1)
        assert bytes(frames[-1].data) == EXIT_MOTOR_MODE
        assert decode_command(frames[-2].data, b.cfg.motors[0].ranges).t_ff < 0.01
        assert not b.rig.motors[1].in_motor_mode
    finally:
        b.close()


def test_zeros_never_time_out():
    b = Bench(timeout_s=0.01)
    try:
        b.core.activate(timeout_s=0.1)
        b.period((0.0, 0.0, 0.0))
        for _ in range(50):
            assert b.period()
        assert b.core.fault is None
    finally:
        b.close()


def test_malformed_and_unexpected_frames_are_counted_and_never_applied(bench):
    bench.core.activate(timeout_s=0.1)
    bench.period((0.0, 0.0, 0.0))
    before = [(s.position, s.velocity, s.torque) for s in bench.core.motors]
    rail = bench.core.rail
    evil = can.Bus(interface="virtual", channel=bench.bus_cfg.channel)
    try:
        for msg in (
            can.Message(arbitration_id=0, data=b"\x01\x00\x00\x00\x00", is_extended_id=False),
            can.Message(arbitration_id=0, data=b"\x09\x80\x00\x80\x08\x00", is_extended_id=False),
            can.Message(arbitration_id=0x55, data=b"\x00" * 8, is_extended_id=False),
            can.Message(arbitration_id=0x10, data=b"\x00" * 6, is_extended_id=False),
            can.Message(arbitration_id=1, is_remote_frame=True, is_extended_id=False),
            can.Message(arbitration_id=0, is_error_frame=True, is_extended_id=False),
        ):
            evil.send(msg)
        bench.core.drain()
    finally:
        evil.shutdown()
    assert bench.core.counters.rejected == {"malformed reply": 1, "unknown motor": 1,
                                            "unexpected id": 1, "malformed sensor frame": 1,
                                            "remote frame": 1, "error frame": 1}
    assert [(s.position, s.velocity, s.torque) for s in bench.core.motors] == before
    assert (bench.core.rail.a, bench.core.rail.b) == (rail.a, rail.b)  # not the 0 of the bad frame


# ---------------------------------------------------------------------------- a whole kick
def _quantised_kick(plan_file: str, t_max: float = 12.0) -> float:
    """Independent of the package's encoder: the torque code by the documented formula
    (truncate (tau + t_max) 4095 / (2 t_max)), held over each 1 ms period, take-off from
    1 kHz samples as simulate_zoh finds it."""
    plan = load_plan(plan_file)
    torques = period_mean_torques(plan, 1000.0, 200)
    step = 2 * t_max / 4095
    q = np.floor((np.clip(torques, -10.0, 10.0) + t_max) / step) * step - t_max
    stepper, det = LegStepper(None, plan.phi0), TakeoffDetector()

    def sample(k):
        th, ra = stepper.joint_positions()
        dth, dra = stepper.joint_velocities()
        det.add_sample(k * 1e-3, [*th, ra], [*dth, dra], stepper.toe_force[1])

    sample(0)
    for k in range(200):
        stepper.advance(1e-3, q[k])
        sample(k + 1)
        if det.result is not None:
            break
    return det.result.velocity


@pytest.mark.parametrize("plan_file", [PLAN_CASE1, PLAN_CASE2])
@pytest.mark.parametrize("latency_ms", [0.0, 1.0])
def test_a_whole_kick_through_the_protocol_is_the_quantised_kick(plan_file, latency_ms):
    cfg = load_motors("config/motors.yaml")
    out = virtual_kick(load_plan(plan_file), cfg, can_latency_s=latency_ms * 1e-3)
    assert out["bridge_fault"] is None and out["frames_rejected"] == {}
    assert out["kick_started"] and out["takeoff_velocity"] is not None
    expected = _quantised_kick(plan_file)
    # same torques on the same 1 ms grid; the rig splits its slices at events, so only the
    # integrator's tolerance (1e-9 relative) separates the two
    assert out["takeoff_velocity"] == pytest.approx(expected, rel=1e-7)
    # and quantisation moves the kick measurably but little against the plain stream
    zoh = simulate_zoh(load_plan(plan_file)).takeoff_velocity
    assert 1e-5 < abs(out["takeoff_velocity"] / zoh - 1) < 5e-3


def test_latency_jitter_changes_the_kick_but_a_constant_latency_does_not():
    cfg = load_motors("config/motors.yaml")
    plan = load_plan(PLAN_CASE1)
    v0 = virtual_kick(plan, cfg)["takeoff_velocity"]
    v2 = virtual_kick(plan, cfg, can_latency_s=2e-3)["takeoff_velocity"]
    vj = virtual_kick(plan, cfg, can_latency_s=1e-3, can_jitter_s=1e-3, seed=3)
    assert v2 == pytest.approx(v0, rel=1e-7)  # pure feed-forward: everything shifts together
    assert vj["bridge_fault"] is None and abs(vj["takeoff_velocity"] / v0 - 1) > 1e-5
    assert math.isfinite(vj["takeoff_velocity"])
