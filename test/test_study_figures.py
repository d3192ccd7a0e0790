"""Study records (joint loads, posture) written, read back and drawn by ``kick plot``; bad
records and bad arguments of bench/open_questions.py give one line and exit 2."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from kick_ros.cli.main import main
from kick_ros.core.joint_loads import kick_joint_loads, peak_loads
from kick_ros.core.leg_inertia import posture_at_impact
from kick_ros.core.plan import save_plan
from kick_ros.core.study_records import read_record, record_kind, write_record, StudyRecordError
from kick_ros.plots.style import SIZES_PX

from conftest import IMPACT_PLANS, PUSH_PLANS

ROOT = Path(__file__).resolve().parents[1]


def kick(*argv: str) -> int:
    try:
        return main(list(argv))
    except SystemExit as exc:
        return int(exc.code)


def _loads_record(path: Path, **override) -> Path:
    plan = IMPACT_PLANS[0]
    res, loads = kick_joint_loads(plan, horizon=0.1, sample_rate_hz=50_000)
    pk = peak_loads(loads, t_end=res.takeoff_time)
    series = {"t": loads.t, "magnitude": loads.magnitude, "f_N": loads.f_N}
    rec = {"label": "test", "kick": {"takeoff_velocity": res.takeoff_velocity, "J": plan.J,
                                     "contact_start": res.contact_start,
                                     "takeoff_time": res.takeoff_time},
           "peaks": pk.to_json_dict(), "series": series, "zoom": series}
    rec.update(override)
    return write_record(path, "joint_loads", rec, command="test")


def test_a_joint_loads_record_is_drawn_by_kick_plot(tmp_path, capsys):
    rec = _loads_record(tmp_path / "loads.json")
    assert record_kind(rec) == "joint_loads"
    doc = read_record(rec)
    assert doc["command"] == "test" and len(doc["series"]["t"]) > 100
    assert kick("plot", str(rec), "--out", str(tmp_path / "fig")) == 0
    png = tmp_path / "fig" / "loads.png"
    assert png.is_file() and str(png) in capsys.readouterr().out
    assert Image.open(png).size == SIZES_PX["joint_loads"]


def test_a_posture_record_is_drawn_by_kick_plot(tmp_path):
    pts = []
    for group, plan in (("case1", IMPACT_PLANS[0]), ("case2", PUSH_PLANS[0]),
                        ("random", IMPACT_PLANS[1])):
        r = posture_at_impact(plan)
        pts.append({"group": group, **r.to_json_dict()})
    rec = write_record(tmp_path / "posture.json", "posture", {"points": pts}, command="test")
    assert kick("plot", str(rec)) == 0          # next to the record by default
    png = tmp_path / "posture.png"
    assert Image.open(png).size == SIZES_PX["posture_scatter"]


def test_a_plan_in_json_is_not_taken_for_a_record(tmp_path):
    p = tmp_path / "plan.json"
    save_plan(IMPACT_PLANS[0], p)
    assert record_kind(p) is None


@pytest.mark.parametrize("override, message", [
    ({"zoom": {"t": [0.0, 1.0]}}, "zoom: no 'magnitude'"),
    ({"series": {"t": [0.0, 1.0], "magnitude": [[1, 2, 3]], "f_N": [0.0, 1.0]}},
     "series: expected t (n >= 2), magnitude (n, 3)"),
    ({"series": {"t": ["a", "b"], "magnitude": [[1, 2, 3]] * 2, "f_N": [0, 0]}},
     "series.t: not a list of numbers"),
])
def test_a_bad_record_is_one_line_exit_2(override, message, tmp_path, capsys):
    rec = _loads_record(tmp_path / "bad.json", **override)
    capsys.readouterr()
    assert kick("plot", str(rec), "--out", str(tmp_path / "fig")) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err


def test_a_record_without_a_required_key_is_rejected(tmp_path, capsys):
    p = tmp_path / "r.json"
    p.write_text(json.dumps({"kind": "posture", "version": 1}))
    with pytest.raises(StudyRecordError, match="has no 'points'"):
        read_record(p)
    assert kick("plot", str(p), "--out", str(tmp_path / "o")) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "has no 'points'" in err[0]


def test_write_record_rejects_an_unknown_kind(tmp_path):
    with pytest.raises(StudyRecordError, match="kind"):
        write_record(tmp_path / "x.json", "elastic_toe", {}, command="x")


@pytest.mark.parametrize("argv, message", [
    (["joint-loads", "no_such_plan.yaml"], "no_such_plan.yaml"),
    (["joint-loads", "results/best_case1_J0.120.yaml", "--rate", "-1"], "--rate: must be a positive"),
    (["joint-loads", "results/best_case1_J0.120.yaml", "--labels", "a", "b"], "--labels: got 2 labels"),
    (["table", "/no/such/run"], "no plan.yaml"),
    (["posture", "--runs", "/no/such/folder"], "--runs /no/such/folder: no such folder"),
    (["posture", "--random", "-3"], "--random: must be >= 0"),
])
def test_open_questions_bench_bad_input_is_one_line_exit_2(argv, message):
    proc = subprocess.run([sys.executable, "bench/open_questions.py", *argv], cwd=ROOT,
                          capture_output=True, text=True)
    assert proc.returncode == 2, proc.stderr
    err = proc.stderr.strip().splitlines()
    assert len(err) == 1 and message in err[0] and "Traceback" not in proc.stderr, err


def test_a_soft_toe_record_is_drawn_by_kick_plot(tmp_path):
    pts = [{"case": case, "motion": "hit" if case == "impact" else "pressed push", "seed": s,
            "K": K, "c_HC": c, "velocity": v * (1 + 0.01 * s), "peak_f_N": f, "contact_s": 1e-3}
           for case, v0 in (("impact", 1.5), ("push", 0.45))
           for K, f in ((1e4, 300.0), (1.7e5, 1300.0), (1.7e7, 11400.0))
           for c in (0.0, 0.25) for s in (1, 2)
           for v in [v0 * (1.0 - 0.1 * (K < 1e5)) * (1.0 - 0.2 * (c > 0))]]
    pts.append({"case": "push", "motion": "strike", "seed": 5, "K": 1.7e7, "c_HC": 0.0,
                "velocity": 1.28, "peak_f_N": 9500.0, "contact_s": 1e-3})
    rec = write_record(tmp_path / "soft.json", "soft_toe", {"points": pts}, command="test")
    assert kick("plot", str(rec), "--out", str(tmp_path / "fig")) == 0
    png = tmp_path / "fig" / "soft.png"
    assert Image.open(png).size == SIZES_PX["posture_scatter"]
    bad = write_record(tmp_path / "bad.json", "soft_toe", {"points": [{"case": "impact"}]},
                       command="test")
    assert kick("plot", str(bad), "--out", str(tmp_path / "fig")) == 2


def test_a_repeated_hits_record_is_written_by_the_bench_and_drawn_by_kick_plot(tmp_path):
    plan = tmp_path / "p.yaml"
    save_plan(IMPACT_PLANS[0], plan)
    out = tmp_path / "hits.json"
    r = subprocess.run([sys.executable, str(ROOT / "bench" / "open_questions.py"), "contacts",
                        str(plan), "--horizon", "0.15", "--rate", "2e5", "--record", str(out)],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert "contacts in 0.15 s" in r.stdout
    doc = read_record(out)
    assert doc["kind"] == "repeated_hits" and len(doc["contacts"]) >= 1
    assert doc["last_takeoff"]["v"] == pytest.approx(doc["contacts"][-1]["dG_y_after"], rel=1e-6)
    assert kick("plot", str(out), "--out", str(tmp_path / "fig")) == 0
    assert Image.open(tmp_path / "fig" / "hits.png").size == SIZES_PX["posture_scatter"]
