"""``kick plot`` and ``kick report`` on a bag recorded by the real node stack: one
``kick run`` of the shipped plan (optimiser, monitor and simulator over DDS, lockstep at
1 kHz, 0.2 s), then every figure of a run and the report, checked against the run's
summary and the model.

The synthetic bags of test_plots.py are written by the same BagWriter from the same wire
contract; this module checks that nothing differs in what the live recorder writes.
The module runs on its own ROS_DOMAIN_ID (conftest.domain_id) with localhost-only
discovery.
"""
from __future__ import annotations

import base64
import json
import re
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")
pytest.importorskip("rclpy")

from conftest import domain_id  # noqa: E402
DOMAIN_ID = domain_id("plot_live")

from kick_ros.cli.main import main  # noqa: E402
from conftest import kick_of_the_default_plan  # noqa: E402
from kick_ros.plots import load_source  # noqa: E402
from kick_ros.plots.posture import figure_posture  # noqa: E402

from test_plots import BAG_FIGURES, KICK_FIGURES, SIZES, png_size  # noqa: E402


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("live") / "run"
    kick_of_the_default_plan(out, domain_id=DOMAIN_ID, timeout_s=120.0)
    return out


def test_plot_of_a_live_run_gives_every_kick_and_bag_figure(run, capsys):
    out = run / "figs"
    assert main(["plot", str(run), "--out", str(out)]) == 0
    assert "skipped" not in capsys.readouterr().err
    for name in KICK_FIGURES + BAG_FIGURES:
        assert png_size(out / name) == SIZES[name], name


def test_live_bag_agrees_with_the_run_summary_and_the_model(run):
    summary = json.loads((run / "summary.json").read_text())
    kick = load_source(run)
    rec = kick.recording
    assert rec is not None and not rec.missing and not rec.faults
    assert rec.series.takeoff_time == pytest.approx(summary["realised_takeoff_time"], abs=1e-9)
    assert rec.series.takeoff_velocity == pytest.approx(summary["realised_velocity"],
                                                        rel=1e-6)
    # the budget curve of the recorded commands is what the monitor counted as applied
    from kick_ros.plots.bag_figures import budget_curve

    assert budget_curve(rec.commands).y[-1] == pytest.approx(summary["J_applied"], rel=1e-9)
    # the recorded leg, drawn: toe on the wall at t = 0, links at the model's lengths
    fig = figure_posture([("live", rec.series, None)], kick.params)
    lines = [ln for ln in fig.axes[0].get_lines() if len(ln.get_xdata()) == 5]
    assert len(lines) == 7  # 0, 0.02, ..., 0.1 and 0.2 s: the run lasts 0.2 s
    assert abs(lines[0].get_xydata()[0][1]) <= 1e-9
    for line in lines:
        lengths = np.hypot(*np.diff(line.get_xydata(), axis=0).T)
        np.testing.assert_allclose(lengths, kick.params.l, atol=1e-9)


def test_report_of_a_live_run(run):
    assert main(["report", str(run), "--frame-ms", "10"]) == 0
    page = (run / "report.html").read_text(encoding="utf-8")
    assert not re.search(r"""(src|href)=["'](?!data:)""", page)  # nothing outside the page
    pngs = re.findall(r"data:image/png;base64,([A-Za-z0-9+/=]+)", page)
    assert len(pngs) == len(KICK_FIGURES + BAG_FIGURES)
    assert all(base64.b64decode(p)[:8] == b"\x89PNG\r\n\x1a\n" for p in pngs)
    (gif,) = re.findall(r"data:image/gif;base64,([A-Za-z0-9+/=]+)", page)
    assert base64.b64decode(gif)[:6] == b"GIF89a"
    summary = json.loads((run / "summary.json").read_text())
    assert f"{summary['realised_velocity']:.5g} m/s" in page
    for row in ("take-off time", "torque consumption J", "t_f", "peak normal force f_N",
                "peak joint reaction, ankle", "faults"):
        assert row in page
