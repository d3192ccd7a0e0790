"""The DE's kick kernel as a setting (``kernel``): "dopri5" by default and mapped as before,
"dop853" on request, validated with one-line errors, and used by the whole run."""
from __future__ import annotations

import json
import math

import pytest

from kick_ros.core.design import KERNELS, PRESETS
from kick_ros.core.errors import OptimizerSettingsError
from kick_ros.core.simulate import METHODS, simulate


def test_the_setting_names_the_simulators_kernels():
    assert KERNELS == METHODS


def test_the_default_maps_as_before_and_dop853_is_recorded():
    s = PRESETS["quick"]
    assert s.kernel == "dopri5" and "kernel" not in s.to_mapping()
    assert s.replace(kernel="dop853").to_mapping()["kernel"] == "dop853"


@pytest.mark.parametrize("changes, words", [
    ({"kernel": "rk4"}, "kernel: must be one of dopri5, dop853, got 'rk4'"),
    ({"kernel": 853}, "kernel: must be one of dopri5, dop853, got 853"),
    ({"kernel": "dop853", "last_contact": True}, "kernel: dop853 does not judge kicks after"),
])
def test_a_bad_kernel_is_a_one_line_error(changes, words):
    with pytest.raises(OptimizerSettingsError) as e:
        PRESETS["quick"].replace(**changes)
    assert words in str(e.value) and "\n" not in str(e.value)


def test_a_quick_run_on_the_dop853_kernel(tmp_path):
    """The DE runs on the 8(5,3) kernel, the file records it, and the DE's best velocity
    is that of its design by the 5(4) kernel at rtol 1e-11 to 1e-7 (both kernels solve the
    same model; the DE's rtol 1e-8)."""
    from kick_ros.core.optimize_run import run_optimize
    s = PRESETS["quick"].replace(population_size=10, generations=3, kernel="dop853")
    out = run_optimize("push", s, seed=1, workers=1, out_dir=tmp_path)
    assert out.evaluator.method == "dop853"
    doc = json.loads((tmp_path / "result.json").read_text())
    assert doc["settings"]["kernel"] == "dop853"
    de_best = out.result.velocity
    assert math.isfinite(de_best)
    from kick_ros.core.simulate import plan_from_design
    ref = simulate(plan_from_design(out.result.x, s.harmonics), horizon=s.horizon_s,
                   rtol=1e-11, atol=1e-13)
    assert ref.takeoff
    assert de_best == pytest.approx(ref.takeoff_velocity, rel=1e-7)
