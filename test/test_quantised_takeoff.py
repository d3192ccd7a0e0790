"""The take-off report on a leg seen through its motors: the replies' 12-bit rates and a
force sensor that is not sampled with them.

A kick through the bridge and the emulated rig on the virtual clock
(:func:`kick_ros.hardware.virtual_kick.virtual_kick`); each control period, the monitor's
detector gets what the bridge publishes then: the motors' latest replies, the rail frame,
and the toe force of ``lag`` periods before (an asynchronous sensor, or a frame late on a
loaded machine: seen in CI, where the wall-clock kick of test_emulated_kick_live reported
0.020 m/s against the rig's 0.206). With :func:`kick_ros.hardware.resolution.monitor_parameters` (the impulse
threshold of the rates' resolution, and a zero force confirmed by the next interval) the
report is the rig's truth to the rates' resolution. With the simulator's settings, the
first rate code step of a push beside a force still reading 0 is "a contact and a
take-off" at a few mm/s; with the threshold alone, an impact's momentum arriving beside a
force still reading 0 is a take-off mid-impact.
"""
from __future__ import annotations

from pathlib import Path

import pytest

pytest.importorskip("can")

from kick_ros.core.plan import load_plan  # noqa: E402
from kick_ros.core.takeoff_detector import DEFAULT_IMPULSE_THRESHOLD_NS, TakeoffDetector  # noqa: E402
from kick_ros.hardware.motors import load_motors  # noqa: E402
from kick_ros.hardware.resolution import cog_velocity_resolution_mps, monitor_parameters  # noqa: E402
from kick_ros.hardware.virtual_kick import virtual_kick  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PLANS = {"impact": ROOT / "results" / "best_case1_J0.120.yaml",
         "push": ROOT / "results" / "best" / "push_J0.12" / "seed1" / "plan.yaml"}


def _kick(case: str, lag: int, threshold_ns: float, *,
          force_may_lag: bool = False) -> tuple[dict, object]:
    det = TakeoffDetector(impulse_threshold_ns=threshold_ns, force_may_lag=force_may_lag)
    forces: list[float] = []

    def on_period(t: float, core) -> None:
        js = core.joint_state()
        if js is None or core.rail is None or core.toe_force is None:
            return
        forces.append(core.toe_force.b)
        if len(forces) > lag and det.result is None:
            theta, dtheta, _ = js
            det.add_sample(t, [*theta, core.rail.a], [*dtheta, core.rail.b], forces[-1 - lag])

    out = virtual_kick(load_plan(PLANS[case]), load_motors(ROOT / "config" / "motors.yaml"),
                       on_period=on_period)
    return out, det.result


@pytest.mark.parametrize("case", ["impact", "push"])
@pytest.mark.parametrize("lag", [0, 1, 3])
def test_the_report_through_the_motors_is_the_rigs_truth(case, lag):
    cfg = load_motors(ROOT / "config" / "motors.yaml")
    seen_through = monitor_parameters(cfg)
    out, seen = _kick(case, lag, seen_through["takeoff_impulse_threshold_ns"],
                      force_may_lag=seen_through["takeoff_force_may_lag"])
    assert out["bridge_fault"] is None and out["takeoff_velocity"] is not None
    assert seen is not None, "no take-off reported"
    # dG_y/dt after take-off (constant), known to one rate code step per joint times its lever
    assert seen.velocity == pytest.approx(out["takeoff_velocity"],
                                          abs=cog_velocity_resolution_mps(cfg))
    # seen a period after the rig's 1 kHz truth, plus the force's lag, plus the confirmation
    assert 0.0 <= seen.takeoff_time - (out["stream_start_s"] + out["takeoff_time"]) \
        <= (lag + 2) * 1e-3 + 1e-9


def test_the_simulators_settings_take_off_early_through_the_motors():
    """Why the two parameters: each one alone leaves a way to report the wrong take-off."""
    cfg = load_motors(ROOT / "config" / "motors.yaml")
    threshold = monitor_parameters(cfg)["takeoff_impulse_threshold_ns"]
    out, seen = _kick("push", 1, DEFAULT_IMPULSE_THRESHOLD_NS)
    assert out["takeoff_velocity"] > 0.4                   # the leg's own kick is whole
    assert seen is not None and seen.velocity < 0.01 and seen.n_samples < 10
    out, seen = _kick("impact", 1, threshold)              # threshold, no confirmation
    assert out["takeoff_velocity"] > 1.5
    assert seen is not None and seen.velocity < 1.0        # mid-impact
