"""``bringup``: sim_node, optimizer and monitor in one process, for users without launch.

``ros2 run kick_ros bringup [--bag DIR] [--real-time-factor R] [--ros-args --params-file
FILE ...]`` builds the
three nodes in one rclpy context, configures and activates the lifecycle ones and spins
them on a ``MultiThreadedExecutor`` until Ctrl-C. The monitor and the optimiser run on
sim time (``use_sim_time`` true): the simulator is the clock. Node parameters come from
``--ros-args`` (``--params-file`` with ``sim_node:``, ``optimizer:`` and ``monitor:``
blocks); with ``--bag DIR`` the monitor records the contract's topics into DIR
(:mod:`kick_ros.nodes.bag_recorder`). The simulator runs in lockstep unless
``--real-time-factor`` says otherwise (this option wins over a params file): one Python
process cannot close a 1 kHz loop through three nodes within each millisecond of wall
time, and at real time the leg would get late commands held over extra periods.

:class:`Stack` is the same assembly as a class; ``kick run`` uses it too.
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any, Mapping, Sequence

__all__ = ["Stack", "isolate_ros_environment", "main"]

#: Domain ids ``kick run`` and the tests pick from when ROS_DOMAIN_ID is unset (the ROS 2
#: docs call 0..101 safe on Linux; the low ones are what other users pick by hand).
_DOMAIN_BASE, _DOMAIN_SPAN = 150, 80


def isolate_ros_environment(*, domain_id: int | None = None) -> dict[str, str]:
    """Keep DDS traffic of this process to itself unless the user already chose.

    Sets ``ROS_DOMAIN_ID`` (``domain_id``, else one derived from the process id in
    [150, 230), which stays inside Fast DDS's port range) and
    ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` when they are not set. Must run before
    ``rclpy.init``. Returns the two values in effect.
    """
    if domain_id is not None:
        os.environ["ROS_DOMAIN_ID"] = str(int(domain_id))
    else:
        os.environ.setdefault("ROS_DOMAIN_ID", str(_DOMAIN_BASE + os.getpid() % _DOMAIN_SPAN))
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    return {k: os.environ[k] for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")}


def _parameters(values: Mapping[str, Any]) -> list[Any]:
    from rclpy.parameter import Parameter

    return [Parameter(name, value=value) for name, value in values.items()]


class Stack:
    """The three nodes of a simulated kick in one context.

    Builds the optimiser first (it obtains the plan, which may run the DE, and publishes
    it latched), then the monitor (recording into ``bag_path`` from its activation when
    given) and the simulator. Call :meth:`start` to configure and activate the lifecycle
    nodes, :meth:`shutdown` to destroy everything (the monitor last, so the bag closes
    after the last message).

    Args:
        context: the rclpy context.
        plan: a plan to run (else the optimiser's parameters decide).
        optimizer, monitor, sim: parameter overrides per node (name -> value).
        bag_path: record the contract's topics into this new bag folder.
    """

    def __init__(self, context: Any, *, plan: Any = None,
                 optimizer: Mapping[str, Any] | None = None,
                 monitor: Mapping[str, Any] | None = None,
                 sim: Mapping[str, Any] | None = None,
                 bag_path: str | Path | None = None) -> None:
        from .bag_recorder import recorder_factory
        from .monitor_node import MonitorNode
        from .optimizer_node import OptimizerNode
        from .sim_node import SimNode

        self.context = context
        self.optimizer: Any = None
        self.monitor: Any = None
        self.sim: Any = None
        try:
            self.optimizer = OptimizerNode(plan=plan, context=context, parameter_overrides=
                                           _parameters({"use_sim_time": True,
                                                        **(optimizer or {})}))
            self.monitor = MonitorNode(
                recorder_factory=None if bag_path is None else recorder_factory(bag_path),
                context=context,
                parameter_overrides=_parameters({"use_sim_time": True, "autostart": True,
                                                 **(monitor or {})}))
            self.sim = SimNode(context=context, parameter_overrides=_parameters(
                {"initial_phi_rad": [float(v) for v in self.optimizer.plan.phi0],
                 **(sim or {})}))
            # in one process the monitor can be told the prediction directly (over the wire
            # it is in the optimiser's diagnostics, predicted_takeoff_velocity_mps)
            self.monitor.takeoff.set_prediction(self.optimizer.prediction.takeoff_velocity)
        except BaseException:
            self.shutdown()
            raise

    @property
    def nodes(self) -> list[Any]:
        """The nodes built so far, optimiser, monitor, simulator."""
        return [n for n in (self.optimizer, self.monitor, self.sim) if n is not None]

    def start(self) -> None:
        """Configure and activate the monitor, then the simulator; RunError if one fails."""
        from ..core.errors import RunError
        from .common import autostart

        for node in (self.monitor, self.sim):
            if not autostart(node):
                raise RunError(f"{node.get_name()}: configure or activate failed (see its log)")

    def shutdown(self) -> None:
        """Destroy the nodes: optimiser, simulator, then the monitor (closing its bag)."""
        for name in ("optimizer", "sim", "monitor"):
            node = getattr(self, name)
            if node is not None:
                setattr(self, name, None)
                try:
                    node.destroy_node()
                except Exception as exc:  # keep tearing down the others
                    print(f"warning: destroying {name}: {exc}", file=sys.stderr)


def main(args: Sequence[str] | None = None) -> int:
    """``ros2 run kick_ros bringup [--bag DIR] [--ros-args ...]``."""
    import rclpy
    from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor

    from ..core.errors import KickError
    from .process import spin_once, start_ros

    argv = list(sys.argv[1:] if args is None else args)
    ros_args = argv[argv.index("--ros-args"):] if "--ros-args" in argv else []
    own = argv[:len(argv) - len(ros_args)]
    parser = argparse.ArgumentParser(prog="bringup", description=__doc__.splitlines()[0])
    parser.add_argument("--bag", type=Path, default=None, metavar="DIR",
                        help="record the contract's topics into this new bag folder")
    parser.add_argument("--real-time-factor", type=float, default=0.0, metavar="R",
                        help="sim_node's real_time_factor (default 0: lockstep, every control "
                             "period waits for its command; 1 = wall clock)")
    opts = parser.parse_args(own)
    context = rclpy.Context()
    try:
        ros = start_ros(["bringup", *ros_args], context=context)
    except KickError as exc:
        print(f"bringup: error: {exc}", file=sys.stderr)
        return 1
    stack: Stack | None = None
    executor: Any = None
    code = 0
    try:
        stack = Stack(context, bag_path=opts.bag,
                      sim={"real_time_factor": float(opts.real_time_factor)})
        stack.start()
        executor = MultiThreadedExecutor(context=context)
        for node in stack.nodes:
            executor.add_node(node)
        while context.ok() and not ros.interrupted:
            spin_once(executor, 0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except KickError as exc:
        print(f"bringup: error: {exc}", file=sys.stderr)
        code = 1
    finally:
        if executor is not None:
            executor.shutdown(timeout_sec=2.0)
        if stack is not None:
            stack.shutdown()
        ros.close()
    return code


if __name__ == "__main__":
    raise SystemExit(main())
