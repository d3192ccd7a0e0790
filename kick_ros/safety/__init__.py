"""The safety monitor's logic, free of rclpy: budget, watchdog, limits, faults, state machine.

The node (:mod:`kick_ros.nodes.monitor_node`) is a thin adapter over
:class:`~kick_ros.safety.monitor_logic.MonitorLogic`.
"""
from .budget_integrator import BudgetIntegrator, squared_norm, trapezoid_energy
from .command import CommandCheck, check_torque_request, clamp_command
from .faults import FaultRecord, MonitorState, Reason
from .limits import JOINTS, MonitorLimits
from .monitor_logic import ZERO, Action, MonitorLogic
from .plan_check import PlanCheck, check_plan, posture_error, wrap_angle
from .takeoff_observer import TakeoffObserver, TakeoffReport
from .watchdog import Watchdog

__all__ = [
    "Action", "BudgetIntegrator", "CommandCheck", "FaultRecord", "JOINTS", "MonitorLimits",
    "MonitorLogic", "MonitorState", "PlanCheck", "Reason", "TakeoffObserver",
    "TakeoffReport", "Watchdog", "ZERO", "check_torque_request", "check_plan", "clamp_command",
    "posture_error", "squared_norm", "trapezoid_energy", "wrap_angle",
]
