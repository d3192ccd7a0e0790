"""One exception class per kind of failure of the science core."""


class KickError(Exception):
    """Base class of every error kick_ros raises on bad input or a failed run."""


class ParameterError(KickError, ValueError):
    """A robot or contact parameter is missing, unknown, of the wrong type or out of range."""


class PlanError(KickError, ValueError):
    """A kick plan is malformed: missing key, wrong shape, non-finite number, out of range."""


class SimulationError(KickError, RuntimeError):
    """The integrator could not finish a kick (step budget, event storm, non-finite state)."""


class OptimizerSettingsError(KickError, ValueError):
    """Optimizer settings or a preset file are malformed: unknown key, wrong type, out of range."""


class EvaluatorError(KickError, RuntimeError):
    """A batch evaluator broke its contract (wrong length, missing field, non-finite cost)."""


class OptimizeOutputError(KickError, OSError):
    """An optimiser run's files (plan, history, result, cache) cannot be written or read."""


class RunError(KickError, RuntimeError):
    """A kick run on the node stack did not complete (no arm, timeout, node failed to start)."""


class HardwareConfigError(KickError, ValueError):
    """A motor description (config/motors.yaml) is malformed: missing key, wrong type, out of
    range, two motors on one CAN id."""


class FrameError(KickError, ValueError):
    """A CAN frame does not follow the motor protocol (wrong length, unknown id)."""


class HardwareError(KickError, RuntimeError):
    """The leg's motors cannot be brought up or driven (a motor does not answer, a bus fails)."""
