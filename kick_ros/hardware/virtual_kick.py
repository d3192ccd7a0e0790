"""A kick through the bridge and the emulated rig on a virtual clock (one process).

:func:`virtual_kick` runs :class:`~kick_ros.hardware.bridge.BridgeCore` (with its
:class:`~kick_ros.hardware.bridge.HeldCommand` source) and
:class:`~kick_ros.hardware.rig.EmulatedRig` on python-can's in-process ``virtual`` bus, fed
with the optimiser's stream (the plan's mean torque over each control period,
:func:`kick_ros.core.zoh.period_mean_torques`), and advances a shared clock by hand: every
control period starts exactly on time and the rig serves its events at ``substep_s``
resolution. What differs from the offline prediction is then only what the protocol and
the bus do (quantisation of every field, the CAN latency), never the scheduling of the
machine it runs on: the deterministic twin of a wall-clock emulated run.
"""
from __future__ import annotations

import itertools
import math
from typing import Any, Callable

from ..core.params import RobotParams
from ..core.plan import KickPlan
from .bridge import BridgeCore, HeldCommand
from .motors import BusConfig, HardwareConfig
from .rig import DEFAULT_RAIL_CAN_ID, DEFAULT_TOE_FORCE_CAN_ID, EmulatedRig

__all__ = ["virtual_kick"]

_channels = itertools.count()


def virtual_kick(plan: KickPlan, config: HardwareConfig, *, can_latency_s: float = 0.0,
                 can_jitter_s: float = 0.0, seed: int = 1, rate_hz: float = 1000.0,
                 horizon_s: float = 0.2, substep_s: float = 1e-4,
                 params: RobotParams | None = None,
                 on_period: Callable[[float, BridgeCore], None] | None = None
                 ) -> dict[str, Any]:
    """Run one kick (see the module docstring); returns the rig's summary plus the
    bridge's counters (``bridge_fault``, ``frames_rejected``, ``periods``).

    Args:
        plan: the kick; config: the motors (their bus is replaced by a virtual one).
        can_latency_s, can_jitter_s, seed: the rig's frame delay, s (see EmulatedRig).
        rate_hz: control periods per second; horizon_s: streamed kick time, s.
        substep_s: resolution at which the rig serves its events, s.
        params: the leg (default: the paper's).
        on_period: called after each control period with the clock (s) and the bridge's
            core: what the bridge would publish then (``core.joint_state()``, the latest
            ``core.rail`` and ``core.toe_force`` frames) is there to read.
    """
    import can

    from ..core.zoh import period_mean_torques

    clock = [0.0]
    now = lambda: clock[0]  # noqa: E731 - the shared virtual clock
    bus_cfg = BusConfig("virtual", f"kick_ros_virtual_kick_{next(_channels)}")
    cfg = config.with_bus(bus_cfg)
    rig_bus = can.Bus(interface="virtual", channel=bus_cfg.channel)
    bridge_bus = can.Bus(interface="virtual", channel=bus_cfg.channel)
    try:
        rig = EmulatedRig(cfg, rig_bus, phi0=plan.phi0, params=params,
                          can_latency_s=can_latency_s, can_jitter_s=can_jitter_s, seed=seed,
                          horizon_s=horizon_s + 0.05, clock=now, use_frame_timestamps=False)
        source = HeldCommand(0.05)

        def serve_rig(until: float) -> None:
            while clock[0] < until - 1e-12:
                _drain_rig(rig, rig_bus, clock[0])
                rig.process(clock[0])
                clock[0] = min(until, clock[0] + substep_s)
            _drain_rig(rig, rig_bus, clock[0])
            rig.process(clock[0])

        core = BridgeCore(cfg, {bus_cfg.key(): bridge_bus}, source=source,
                          reply_timeout_s=max(0.02, 4 * (can_latency_s + can_jitter_s) + 0.005),
                          rail_can_id=DEFAULT_RAIL_CAN_ID,
                          toe_force_can_id=DEFAULT_TOE_FORCE_CAN_ID, clock=now,
                          sleep=lambda dt: serve_rig(clock[0] + dt))
        core.activate(timeout_s=1.0)

        period = 1.0 / rate_hz
        n = int(math.floor(horizon_s * rate_hz + 1e-9))
        torques = period_mean_torques(plan, rate_hz, n)
        settle = int(math.ceil((2 * (can_latency_s + can_jitter_s) + 0.003) * rate_hz))
        t_start = clock[0] + settle * period
        k_total = settle + n + settle
        for k in range(k_total):
            t_k = clock[0]
            j = k - settle
            tau = torques[j] if 0 <= j < n else (0.0, 0.0, 0.0)
            source.on_command(tau, t_k)
            core.step(t_k)
            serve_rig(t_k + period)
            if on_period is not None:
                on_period(clock[0], core)
        out = rig.summary()
        out.update(bridge_fault=None if core.fault is None else
                   f"{core.fault[0].value}: {core.fault[1]}",
                   frames_rejected=dict(core.counters.rejected), periods=core.periods,
                   stream_start_s=t_start)
        return out
    finally:
        rig_bus.shutdown()
        bridge_bus.shutdown()


def _drain_rig(rig: EmulatedRig, bus: Any, now_s: float) -> None:
    msg = bus.recv(timeout=0.0)
    while msg is not None:
        rig.receive(msg, now_s)
        msg = bus.recv(timeout=0.0)
