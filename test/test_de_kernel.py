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
    same model; the DE's rtol is the 8(5,3) kernel's own, 2e-8)."""
    from kick_ros.core.optimize_run import run_optimize
    s = PRESETS["quick"].replace(population_size=10, generations=3, kernel="dop853")
    out = run_optimize("push", s, seed=1, workers=1, out_dir=tmp_path)
    assert out.evaluator.method == "dop853"
    assert (out.evaluator.rtol, out.evaluator.atol) == (2e-8, 2e-10)
    doc = json.loads((tmp_path / "result.json").read_text())
    assert doc["settings"]["kernel"] == "dop853"
    de_best = out.result.velocity
    assert math.isfinite(de_best)
    from kick_ros.core.simulate import plan_from_design
    ref = simulate(plan_from_design(out.result.x, s.harmonics), horizon=s.horizon_s,
                   rtol=1e-11, atol=1e-13)
    assert ref.takeoff
    assert de_best == pytest.approx(ref.takeoff_velocity, rel=1e-7)


def test_the_dop853_screening_tolerance_is_as_accurate_as_the_5_4_kernels():
    """BATCH_TOLERANCES gives the 8(5,3) kernel its own screening rtol (2e-8): at it, its
    take-off velocity errors against rtol 1e-12 (median and 90th percentile) are at most the 5(4)
    kernel's at its 1e-8 on 40 rows of each bench population (README "Speed" has 200; the
    long pushes of the exact-budget run are the binding ones, 6.6e-9 against 7.9e-9
    median). Fails when a kernel change makes the looser rtol less accurate than today's."""
    import sys
    from pathlib import Path

    import numpy as np

    from kick_ros.core.simulate import BATCH_TOLERANCES, evaluate_batch
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
    from bench_kernel import (impact_population, push_population, random_population,
                              run_push_population)
    assert BATCH_TOLERANCES["dopri5"] == (1e-8, 1e-10)
    for rows, horizon, stop in ((random_population, 0.15, False), (push_population, 0.2, True),
                                (impact_population, 0.2, False),
                                (run_push_population, 0.2, True)):
        X = rows(40, 1)

        def v(**kw):
            r = evaluate_batch(X, h=10, horizon=horizon, workers=1, stop_when_dphi1_positive=stop,
                               **kw)
            return np.where(r.takeoff, r.takeoff_velocity, np.nan)
        ref = v(method="dop853", rtol=1e-12, atol=1e-14, hmax=1e-4)
        e54 = np.abs(v(method="dopri5") - ref) / np.abs(ref)
        e853 = np.abs(v(method="dop853") - ref) / np.abs(ref)
        ok = np.isfinite(e54) & np.isfinite(e853)
        assert ok.sum() >= 30, rows.__name__
        for q in (50, 90):  # not the largest: one random kick takes off at another event
            assert np.percentile(e853[ok], q) <= np.percentile(e54[ok], q), (rows.__name__, q)
