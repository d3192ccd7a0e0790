"""The motor bridge's test stand, shared by test/test_motor_bridge_node.py and
test/test_motor_bridge_timed.py: the real ``MotorBridgeNode`` on a python-can virtual
channel of its own, a node named ``monitor`` beside it (the bridge's peer, with a publisher on
the actuators' command topic), optionally the emulated rig answering on the same channel in a
thread, and each node spun by an executor thread of its own, all in one fresh rclpy Context.
A test module subclasses :class:`BridgeStand` and adds its own publishers, subscriptions and
threads in :meth:`BridgeStand.wire`."""
from __future__ import annotations

import gc
import itertools
import os
import threading
from pathlib import Path
from typing import Any

import can
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray

from kick_ros.contract import EFFORT_COMMANDS
from kick_ros.hardware.motors import BusConfig, load_motors
from kick_ros.hardware.rig import EmulatedRig
from kick_ros.nodes import gc_policy
from kick_ros.nodes.common import COMMAND_QOS
from kick_ros.nodes.motor_bridge import MotorBridgeNode

from conftest import SpinThread

#: The shipped motor table (ids, gear ratios, CAN field ranges).
CFG = load_motors(Path(__file__).resolve().parents[1] / "config" / "motors.yaml")
#: The rig's initial joint angles (rad): a crouch away from the wall.
PHI0 = (1.2, -0.6, 0.6)
#: The bridge's parameters on the stand: the virtual bus, reply and activation timeouts relaxed
#: (2 s, so that a loaded machine cannot fake a silent motor), 20 Hz diagnostics, no
#: autostart (a test drives the lifecycle).
BRIDGE_PARAMS: dict[str, Any] = {"can_interface": "virtual", "reply_timeout_s": 2.0,
                                 "activate_timeout_s": 2.0, "diagnostics_rate_hz": 20.0,
                                 "autostart": False}
_channels = itertools.count()


class BridgeStand:
    """The bridge (``bridge_class``), the ``monitor`` node, the rig (``with_rig``) and their
    threads. ``params`` override :data:`BRIDGE_PARAMS`; ``rig_options`` go to
    :class:`EmulatedRig`. :meth:`close` stops and destroys everything."""

    bridge_class: type[MotorBridgeNode] = MotorBridgeNode

    def __init__(self, *, domain_id: int, params: dict[str, Any], with_rig: bool = True,
                 rig_options: dict[str, Any] | None = None) -> None:
        self.channel = f"{type(self).__module__}_{os.getpid()}_{next(_channels)}"
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        values = {**BRIDGE_PARAMS, "can_channel": self.channel, **params}
        self.bridge = self.bridge_class(context=self.ctx, parameter_overrides=[
            Parameter(k, value=v) for k, v in values.items()])
        self.node = Node("monitor", context=self.ctx)
        self.cmd = self.node.create_publisher(Float64MultiArray, EFFORT_COMMANDS.name,
                                              COMMAND_QOS)
        self.stop = threading.Event()
        self.threads: list[threading.Thread] = []
        self.rig: EmulatedRig | None = None
        self.rig_bus: can.BusABC | None = None
        if with_rig:
            self.rig_bus = can.Bus(interface="virtual", channel=self.channel)
            self.rig = EmulatedRig(CFG.with_bus(BusConfig("virtual", self.channel)), self.rig_bus,
                                   phi0=list(PHI0), motor_timeout_s=0.0, **(rig_options or {}))
            self.threads.append(threading.Thread(target=self.rig.run, args=(self.stop,),
                                                 daemon=True))
        self.wire()
        self.executors: list[SingleThreadedExecutor] = []
        self.spinners: list[SpinThread] = []
        for n in (self.bridge, self.node):
            ex = SingleThreadedExecutor(context=self.ctx)
            ex.add_node(n)
            self.executors.append(ex)
            self.spinners.append(SpinThread(ex))
        # The garbage collector as the motor_bridge executable has it (run_with_priority,
        # run_node): what was built before is frozen, collections only between the bridge's
        # periods (gc_policy). Left automatic, a full collection of the whole pytest heap
        # stops every thread here, bridge and stand-in monitor alike: 100-300 ms under load,
        # measured (the monitor's heartbeat 300 ms late at the bridge: a heartbeat timeout;
        # the control loop skipping a plan's 40 ms level), a pause the leg's bridge has not.
        self._gc_was = (gc.isenabled(), gc_policy.manual())
        gc.collect()
        gc.freeze()
        gc_policy.take_over()
        for th in [*self.threads, *self.spinners]:
            th.start()

    def wire(self) -> None:
        """The test module's publishers, subscriptions, buses and threads (before any thread
        starts)."""

    def unwire(self) -> None:
        """Release what :meth:`wire` opened (after the nodes are destroyed)."""

    def close(self) -> None:
        self.stop.set()
        for th in self.spinners:
            th.stop()
        for th in self.threads:
            th.join(timeout=5.0)
        self.bridge.destroy_node()
        self.node.destroy_node()
        if self.rig_bus is not None:
            self.rig_bus.shutdown()
        self.unwire()
        rclpy.shutdown(context=self.ctx)
        enabled, manual = self._gc_was
        if not manual:
            gc_policy.give_back()
            if not enabled:
                gc.disable()
        gc.unfreeze()
