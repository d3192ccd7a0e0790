"""``kick optimize`` end to end on the real simulator: the quick preset's Case 1 velocity, the
run's files, ``kick simulate`` agreement, seed reproducibility across worker counts, Ctrl-C,
the tight re-check, the result cache and bad input.

Every run is seeded; no assertion is about time.
"""
from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from kick_ros.cli.main import main
from kick_ros.core.de_history import HISTORY_COLUMNS
from kick_ros.core.design import PRESETS, load_preset, find_config_file
from kick_ros.core.evaluator import KickEvaluator
from kick_ros.core.optimize_run import run_optimize
from kick_ros.core.recheck import RECHECK_AGREEMENT, recheck_candidates
from kick_ros.core.result_cache import ResultCache, cache_key
from kick_ros.core.plan import load_plan
from kick_ros.core.simulate import design_vector, evaluate_batch, simulate

from conftest import IMPACT_PLANS

#: The quick preset's stated Case 1 velocity (docs/optimizer.md: 47 of 48 seeds reach it).
QUICK_CASE1_VELOCITY = 1.2
#: The seed the test runs (any seed of the measured set would do; the run is deterministic).
QUICK_TEST_SEED = 1
ROOT = Path(__file__).resolve().parents[1]
KICK = [sys.executable, "-m", "kick_ros.cli.main"]
TINY = ["--set", "population_size=16", "--set", "generations=12"]


def kick(*argv: str) -> int:
    """Run the kick command in-process; argparse errors become their exit code."""
    try:
        return main(list(argv))
    except SystemExit as exc:
        return int(exc.code)


def simulate_json(path: Path, capsys) -> dict:
    capsys.readouterr()
    assert kick("simulate", "--json", str(path)) == 0
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def read_history(path: Path) -> list[dict]:
    with path.open() as fh:
        return list(csv.DictReader(fh))


# --- the quick preset ------------------------------------------------------------------------

def test_quick_preset_reaches_its_case1_velocity_and_kick_simulate_agrees(tmp_path, capsys):
    out = tmp_path / "quick"
    rc = kick("optimize", "--case", "impact", "--preset", "quick", "--seed", str(QUICK_TEST_SEED),
              "--out", str(out), "--progress", "none")
    assert rc == 0
    plan = load_plan(out / "plan.yaml")
    quick = load_preset("quick", find_config_file())
    ex = plan.extra
    assert ex["case"] == "impact" and ex["seed"] == QUICK_TEST_SEED and ex["recheck_passed"] is True
    assert ex["settings"] == quick.to_mapping()
    assert ex["score"] >= QUICK_CASE1_VELOCITY
    # J analytic, within the preset's budget (exactly alpha in exact-budget mode)
    assert ex["J"] == pytest.approx(plan.J, rel=1e-12)
    tol = 1e-12 if quick.exact_budget else quick.eps
    assert abs(plan.J - quick.alpha) <= tol * (1 + 1e-9)
    # the tight re-check agrees, and kick simulate prints the very same velocity
    assert abs(ex["score_tight"] - ex["score"]) <= RECHECK_AGREEMENT * ex["score"]
    doc = simulate_json(out / "plan.yaml", capsys)
    assert doc["takeoff"] is True and doc["takeoff_velocity"] == ex["score"]
    assert doc["takeoff_time"] == ex["takeoff_time"]
    # history: one row per generation, best velocity never decreasing once feasible
    rows = read_history(out / "history.csv")
    assert list(rows[0]) == list(HISTORY_COLUMNS)
    assert [int(r["generation"]) for r in rows] == list(range(1, quick.generations + 1))
    v = np.array([float(r["best_velocity"]) for r in rows])
    v = v[np.isfinite(v)]
    if quick.exact_budget:  # one tolerance for the whole run: the best is monotone
        assert np.all(np.diff(v) >= 0.0)
    result = json.loads((out / "result.json").read_text())
    assert result["velocity"] == ex["score"] and result["interrupted"] is False


# --- reproducibility ---------------------------------------------------------------------------

@pytest.mark.parametrize("case, extra", [("impact", []), ("push", ["--exact-budget"])])
def test_same_seed_same_files_bit_for_bit_with_1_or_2_workers(tmp_path, case, extra):
    files = {}
    for workers in ("1", "2"):
        out = tmp_path / f"w{workers}"
        rc = kick("optimize", "--case", case, "--preset", "paper", "--seed", "7", *TINY, *extra,
                  "--workers", workers, "--out", str(out), "--progress", "none")
        assert rc == 0
        files[workers] = [(out / name).read_bytes() for name in ("plan.yaml", "history.csv")]
    assert files["1"] == files["2"]
    other = tmp_path / "other_seed"
    assert kick("optimize", "--case", case, "--preset", "paper", "--seed", "8", *TINY, *extra,
                "--out", str(other), "--progress", "none") == 0
    assert (other / "plan.yaml").read_bytes() != files["1"][0]


def test_progress_prints_one_line_per_generation_off_a_terminal(tmp_path, capsys):
    capsys.readouterr()
    assert kick("optimize", "--case", "impact", "--preset", "paper", "--seed", "3", *TINY,
                "--out", str(tmp_path), "--progress", "auto") == 0
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("gen ")]
    assert [int(ln.split()[1].split("/")[0]) for ln in lines] == list(range(1, 13))


def test_progress_bar_when_asked(tmp_path, capsys):
    capsys.readouterr()
    assert kick("optimize", "--case", "impact", "--preset", "paper", "--seed", "3", *TINY,
                "--out", str(tmp_path), "--progress", "bar") == 0
    cap = capsys.readouterr()
    assert "12/12" in cap.err and "gen" in cap.err          # the tqdm bar, on stderr
    assert not any(ln.startswith("gen ") for ln in cap.out.splitlines())


# --- Ctrl-C ----------------------------------------------------------------------------------

def _sigint_as_in_a_terminal() -> None:
    """The child gets SIGINT as a shell's foreground job does (default action, unblocked):
    a disposition of SIG_IGN or a blocked SIGINT in the test process (some libraries leave
    one behind) would pass to the child across exec and the Ctrl-C would never arrive."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


def test_ctrl_c_stops_cleanly_and_keeps_the_best_plan(tmp_path, capsys):
    out = tmp_path / "interrupted"
    proc = subprocess.Popen(
        KICK + ["optimize", "--case", "impact", "--preset", "paper", "--exact-budget", "--seed", "5",
                "--out", str(out), "--progress", "lines"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
        env={**os.environ, "PYTHONUNBUFFERED": "1"}, preexec_fn=_sigint_as_in_a_terminal)
    watchdog = threading.Timer(300.0, proc.kill)  # never hang the suite
    watchdog.start()
    try:
        seen = 0
        for line in proc.stdout:  # type: ignore[union-attr]
            if line.startswith("gen "):
                seen += 1
                if seen == 2:
                    proc.send_signal(signal.SIGINT)
                    break
        rest, err = proc.communicate()
    finally:
        watchdog.cancel()
    assert seen == 2, err
    assert proc.returncode == 130, f"exit {proc.returncode}; stdout after the signal:\n{rest[-3000:]}\n{err}"
    assert "interrupted after" in rest
    plan = load_plan(out / "plan.yaml")  # exists and is a valid plan
    ex = plan.extra
    assert ex["interrupted"] is True
    assert 2 <= ex["generations_completed"] < 200
    assert ex["score"] is not None and ex["score"] > 0.0
    assert abs(plan.J - 0.12) < 1e-12
    rows = read_history(out / "history.csv")
    assert len(rows) == ex["generations_completed"]
    result = json.loads((out / "result.json").read_text())
    assert float(rows[-1]["best_velocity"]) == result["de_best_velocity"]
    assert simulate_json(out / "plan.yaml", capsys)["takeoff_velocity"] == ex["score"]


# --- the tight re-check -------------------------------------------------------------------------

def test_recheck_keeps_agreeing_kicks_and_drops_disagreeing_or_broken_ones():
    X = np.stack([design_vector(p) for p in IMPACT_PLANS])
    loose = evaluate_batch(X, h=10)
    assert loose.takeoff.all()
    v = loose.takeoff_velocity.copy()
    v[1] *= 1.0 + 20 * RECHECK_AGREEMENT  # as if the screening run had found a hole
    got = recheck_candidates(X, v, loose.takeoff_time, case="impact", h=10)
    assert [c.survived for c in got] == [True, False, True]
    assert "differs" in got[1].reason
    assert got[0].relative_difference <= RECHECK_AGREEMENT
    # the same impact kicks judged as pushes break (20): the foot turns counter-clockwise
    push = recheck_candidates(X, loose.takeoff_velocity, loose.takeoff_time, case="push", h=10)
    assert not any(c.survived for c in push) and all("dphi1" in c.reason for c in push)


class LyingEvaluator(KickEvaluator):
    """The real simulator, but half the kicks (by the parity of t_f in microseconds) are
    reported 0.05 m/s faster: a stand-in for holes in event detection, which an optimiser
    finds and exploits."""

    LIE = 0.05

    def __call__(self, X):
        out = super().__call__(X)
        lie = np.floor(X[:, 30] * 1e6) % 2 == 0
        v = np.where(lie & out.takeoff, out.takeoff_velocity + self.LIE, out.takeoff_velocity)
        return type(out)(**{**out.__dict__, "takeoff_velocity": v})


def test_run_reports_the_best_that_survives_the_recheck():
    s = PRESETS["paper"].replace(population_size=16, generations=4, exact_budget=True)
    ev = LyingEvaluator(h=10, workers=1)
    o = run_optimize("impact", s, seed=2, evaluator=ev)
    assert o.recheck.dropped, "the lying best few must be dropped"
    assert o.recheck.chosen is not None and o.recheck.chosen.survived
    truth = simulate(o.plan).takeoff_velocity
    assert o.plan.extra["score"] == truth
    assert abs(o.recheck.chosen.tight_velocity - truth) <= RECHECK_AGREEMENT * truth
    assert all(c.loose_velocity > c.tight_velocity + 0.9 * ev.LIE for c in o.recheck.dropped)


# --- the cache for the optimiser node -----------------------------------------------------------

def test_result_cache_hits_on_equal_settings_only(tmp_path):
    s = PRESETS["paper"].replace(population_size=12, generations=6, exact_budget=True)
    cache = ResultCache(tmp_path / "cache")
    plan1, hit1 = cache.get_or_run("impact", s, seed=4, workers=1)
    plan2, hit2 = cache.get_or_run("impact", s, seed=4, workers=2)
    assert (hit1, hit2) == (False, True)
    assert np.array_equal(plan1.a, plan2.a) and plan1.t_f == plan2.t_f
    assert plan2.extra["score"] == plan1.extra["score"]
    keys = {cache_key("impact", s, 4), cache_key("impact", s, 5), cache_key("push", s, 4),
            cache_key("impact", s.replace(generations=7), 4)}
    assert len(keys) == 4
    # a damaged entry is a miss, not a crash
    key = cache_key("impact", s, 4)
    (cache.path(key) / "plan.yaml").write_text("t_f: [")
    assert cache.lookup(key) is None


# --- bad input -------------------------------------------------------------------------------

@pytest.mark.parametrize("argv, word", [
    (["--case", "impact", "--preset", "nope"], "preset"),
    (["--case", "kick"], "--case"),
    (["--case", "impact", "--set", "bogus=1"], "bogus"),
    (["--case", "impact", "--set", "population_size=2"], "population_size"),
    (["--case", "impact", "--set", "generations=abc"], "generations"),
    (["--case", "impact", "--set", "t_f_range_s=[0.1,0.05]"], "t_f_range_s"),
    (["--case", "impact", "--set", "noequals"], "KEY=VALUE"),
    (["--case", "impact", "--workers", "0"], "--workers"),
    (["--case", "impact", "--seed", "-3"], "--seed"),
    (["--case", "impact", "--config", "/nonexistent/optimizer.yaml"], "cannot read"),
    (["--case", "impact", "--params", "/nonexistent/robot.yaml"], "cannot read"),
])
def test_bad_input_is_one_line_and_exit_2(argv, word, capsys, tmp_path):
    capsys.readouterr()
    rc = kick("optimize", *argv, "--out", str(tmp_path / "o"), "--progress", "none")
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert len(err.splitlines()) == 1 and word in err, err


def test_out_that_is_a_file_is_one_line_and_exit_2(tmp_path, capsys):
    f = tmp_path / "afile"
    f.write_text("")
    capsys.readouterr()
    rc = kick("optimize", "--case", "impact", "--out", str(f), "--progress", "none")
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "--out" in err, err


def test_bad_input_in_a_subprocess_has_no_traceback(tmp_path):
    proc = subprocess.run(KICK + ["optimize", "--case", "impact", "--set", "eps=-1",
                                  "--out", str(tmp_path)], capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr and proc.stderr.count("\n") == 1 and "eps" in proc.stderr
