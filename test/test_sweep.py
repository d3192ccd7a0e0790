"""``kick sweep`` and the population on Dask, with a real LocalCluster of worker processes.

A sweep equals the same cells run one after another in this process (the run folders' plan
and history bytes, and every number of the table but wall time and worker); a worker process
killed mid-sweep loses nothing; a rerun skips the finished cells; a bad SPEC is one line and
exit 2 before anything is written; a run with its population on the cluster is the same bit
for bit as a local run.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

distributed = pytest.importorskip("distributed")

from kick_ros.cli.main import main  # noqa: E402
from kick_ros.core.design import PRESETS  # noqa: E402
from kick_ros.core.optimize_run import run_optimize  # noqa: E402
from kick_ros.sweep.population import DaskKickEvaluator, chunk_rows  # noqa: E402
from kick_ros.sweep.runner import run_cell, run_sweep  # noqa: E402
from kick_ros.sweep.spec import SweepSpecError, load_spec, spec_from_mapping  # noqa: E402
from kick_ros.sweep.store import SweepStore, read_table  # noqa: E402

#: Columns that differ between two runs of the same cell (time, place).
VOLATILE = ("wall_s", "worker")

TINY = {"preset": "quick", "population_size": 8, "generations": 6}


@pytest.fixture(scope="module")
def client():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0", silence_logs=50) as cluster, \
            distributed.Client(cluster) as c:
        yield c


def _spec(tmp_path: Path, fixed: dict, grid: dict | None = None) -> Path:
    path = tmp_path / "spec.yaml"
    path.write_text(yaml.safe_dump({"grid": grid or {"case": ["impact", "push"], "seed": [1, 2]},
                                    "fixed": fixed}))
    return path


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """The 4-cell SPEC and its table run one cell after another in this process."""
    root = tmp_path_factory.mktemp("tiny")
    spec = load_spec(_spec(root, TINY))
    return spec, _sequential(spec, root / "seq"), root / "seq"


def _sequential(spec, out: Path) -> list[dict]:
    """The same cells, run one after another in this process, written the same way."""
    store = SweepStore(out)
    store.prepare(spec)
    for cell in spec.cells:
        got = run_cell(cell)
        store.write_cell(cell, got.files, {"key": cell.key, "worker": got.worker})
    store.write_table(spec)
    return read_table(out / "results.csv")


def _stable(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in VOLATILE} for r in rows]


def _same_folders(spec, a: Path, b: Path) -> None:
    for cell in spec.cells:
        for name in ("plan.yaml", "history.csv"):
            assert (a / "runs" / cell.name / name).read_bytes() == \
                (b / "runs" / cell.name / name).read_bytes(), (cell.name, name)


def test_sweep_equals_the_cells_run_one_after_another(client, tiny, tmp_path):
    spec, want, seq = tiny
    assert len(spec.cells) == 4
    report = run_sweep(spec, tmp_path / "dask", client=client)
    assert (report.done, report.skipped, report.failed, report.rows) == (4, 0, [], 4)
    got = read_table(tmp_path / "dask" / "results.csv")
    assert _stable(got) == _stable(want)
    assert [r["case"] for r in got] == ["impact", "impact", "push", "push"]
    assert all(float(r["velocity"]) > 0 for r in got)
    # the motion's columns come from each run folder's result.json
    for r in got:
        motion = json.loads((tmp_path / "dask" / r["run_dir"] / "result.json").read_text())["motion"]
        assert r["contact_throughout"] == str(motion["contact_throughout"])
        start = motion["contact_start"]
        assert r["contact_start"] == ("" if start is None else repr(start))
    assert {r["worker"].split(" pid ")[0] for r in got} <= set(client.scheduler_info()["workers"])
    _same_folders(spec, tmp_path / "dask", seq)


def test_a_killed_worker_loses_nothing(tiny, tmp_path):
    spec, want, seq = tiny
    killed: list[int] = []
    # a cluster of its own: the killed worker's restart must not slow the other tests
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0", silence_logs=50) as cluster, \
            distributed.Client(cluster) as client:

        def kill_a_busy_worker(ev) -> None:
            if killed:
                return
            busy = [w for w, keys in client.processing().items() if keys]
            if busy:  # a worker with a cell in hand: kill its process
                pid = client.run(os.getpid, workers=[busy[0]])[busy[0]]
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)

        report = run_sweep(spec, tmp_path / "killed", client=client, on_event=kill_a_busy_worker)
    assert killed, "no worker was busy when the first cell finished: nothing was tested"
    assert (report.done, report.failed, report.rows) == (4, [], 4)
    got = read_table(tmp_path / "killed" / "results.csv")
    # only a cell finished before the kill can name the killed worker
    assert sum(r["worker"].endswith(f" pid {killed[0]}") for r in got) <= 1
    assert _stable(got) == _stable(want)
    _same_folders(spec, tmp_path / "killed", seq)
    assert sorted(p.name for p in (tmp_path / "killed" / "runs").iterdir()) == \
        sorted(c.name for c in spec.cells)  # no temporary or half folder left


def test_a_rerun_skips_finished_cells(client, tmp_path):
    out = tmp_path / "sweep"
    half = load_spec(_spec(tmp_path, TINY, {"case": ["impact"], "seed": [1, 2]}))
    run_sweep(half, out, client=client)
    first = {c.name: (out / "runs" / c.name / "result.json").stat().st_mtime_ns for c in half.cells}
    full = load_spec(_spec(tmp_path, TINY))
    # a temporary folder of a killed sweep, and a folder without its cell record: not results
    (out / "runs" / ".tmp-junk").mkdir()
    broken = out / "runs" / full.cells[3].name
    broken.mkdir()
    (broken / "plan.yaml").write_text("half")
    seen = []
    report = run_sweep(full, out, client=client, on_start=lambda todo, skipped: seen.append((todo, skipped)))
    assert seen == [(2, 2)] and report.done == 2 and report.rows == 4
    assert {c.name: (out / "runs" / c.name / "result.json").stat().st_mtime_ns
            for c in half.cells} == first
    assert not (out / "runs" / ".tmp-junk").exists()
    again = run_sweep(full, out, client=client)
    assert (again.done, again.skipped) == (0, 4)
    assert len(read_table(out / "results.csv")) == 4
    # the table of a sub-grid, from the finished cells, without running anything
    assert main(["sweep", str(_spec(tmp_path, TINY, {"case": ["push"], "seed": [2, 1]})),
                 "--out", str(out), "--table-only"]) == 0
    assert [(r["case"], r["seed"]) for r in read_table(out / "results.csv")] == \
        [("push", "2"), ("push", "1")]


@pytest.mark.parametrize("doc, field", [
    ({"grid": {"case": ["impact"], "seed": [1], "alpah": [0.1]}}, "grid.alpah"),
    ({"grid": {}}, "grid"),
    ({"grid": {"case": ["impact"], "seed": []}}, "grid.seed"),
    ({"grid": {"case": ["impact"], "seed": [1], "alpha": [0.1, -0.2]}}, "grid.alpha"),
    ({"grid": {"case": ["impact"], "seed": ["one"]}}, "grid.seed"),
    ({"grid": {"case": ["kick"], "seed": [1]}}, "grid.case"),
    ({"grid": {"case": ["impact"], "seed": [1], "K": [1.7e7, -1.0]}}, "grid.K"),
    ({"grid": {"case": ["impact"], "seed": [1]}, "fixed": {"crossover_rate": 1.5}},
     "fixed.crossover_rate"),
    ({"grid": {"case": ["impact"], "seed": [1]}, "fixed": {"masses_kg": [1.0, 2.0]}},
     "fixed.masses_kg"),
    ({"grid": {"case": ["impact"]}}, "seed"),
    ({"grid": {"case": ["impact"], "seed": [1, 1]}}, "grid.seed"),
])
def test_a_bad_spec_is_one_line_and_exit_2(tmp_path, capsys, doc, field):
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(doc))
    code = main(["sweep", str(path), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and f": error: {field}:" in err[0], err
    assert not (tmp_path / "out").exists()


def test_spec_cells_are_keyed_by_what_decides_them():
    doc = {"grid": {"case": ["impact"], "seed": [1, 2], "K": [1.7e6, 1.7e7]},
           "fixed": {"preset": "quick", "alpha": 0.06, "t_f_max_s": 0.12}}
    spec = spec_from_mapping(doc)
    assert len(spec.cells) == 4 and len({c.key for c in spec.cells}) == 4
    c = spec.cells[1]
    assert c.values == {"case": "impact", "seed": 1, "K": 1.7e7}
    assert c.params.contact_stiffness_n_per_m == 1.7e7 and c.settings.alpha == 0.06
    assert c.settings.t_f_range_s == (0.02, 0.12)
    # K = 1.7e7 is the default robot: the same key as a SPEC that does not name K
    plain = spec_from_mapping({"grid": {"case": ["impact"], "seed": [1]},
                               "fixed": {"preset": "quick", "alpha": 0.06, "t_f_max_s": 0.12}})
    assert plain.cells[0].key == c.key
    with pytest.raises(SweepSpecError, match="^fixed.K: also in grid"):
        spec_from_mapping({"grid": {"case": ["impact"], "seed": [1], "K": [1.0]}, "fixed": {"K": 2.0}})


@pytest.mark.parametrize("case", ["impact", "push"])
def test_population_on_the_cluster_is_bit_for_bit_local(client, case):
    s = PRESETS["quick"].replace(population_size=10, generations=5)
    local = run_optimize(case, s, seed=5, workers=1)
    ev = DaskKickEvaluator(client, h=s.harmonics, horizon=s.horizon_s, chunk=3,
                           stop_when_dphi1_positive=case == "push")
    remote = run_optimize(case, s, seed=5, workers=1, evaluator=ev)
    assert ev.n_tasks >= 2 * s.generations  # the batches really were cut and sent
    np.testing.assert_array_equal(remote.result.population, local.result.population)
    np.testing.assert_array_equal(remote.result.population_velocity,
                                  local.result.population_velocity)
    assert remote.summary["velocity"] == local.summary["velocity"]
    assert [h.best_velocity for h in remote.result.history] == \
        [h.best_velocity for h in local.result.history]


def test_chunk_rows():
    # a chunk carries >= overhead / (0.1 * kick) rows (60 here), and at most 2 chunks per thread
    assert chunk_rows(200, 2, task_overhead_s=3e-3, kick_s=5e-4) == 67  # 3 chunks of >= 60
    assert chunk_rows(200, 64, task_overhead_s=3e-3, kick_s=5e-4) == 67
    assert chunk_rows(30, 8, task_overhead_s=3e-3, kick_s=5e-4) == 30  # one task
    assert chunk_rows(200, 2, task_overhead_s=3e-3, kick_s=5e-3) == 50  # 4 chunks of >= 6
    assert chunk_rows(200, 64, task_overhead_s=0.0, kick_s=5e-4) == 2  # 128 chunks


BLOCK = '''
import sys
class _Block:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ("dask", "distributed"):
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return None
sys.meta_path.insert(0, _Block())
'''


def test_without_dask_the_verbs_say_what_to_install(tmp_path):
    (tmp_path / "sitecustomize.py").write_text(BLOCK)
    env = dict(os.environ, PYTHONPATH=str(tmp_path))
    spec = _spec(tmp_path, TINY)
    verbs = [["sweep", str(spec), "--out", str(tmp_path / "out")],
             ["optimize", "--case", "impact", "--scheduler", "local", "--out", str(tmp_path / "opt")]]
    # both verbs in one interpreter (one import of kick_ros), each its own exit code and stderr
    code = ("import contextlib, io, json\nfrom kick_ros.cli.main import main\n"
            f"for argv in {verbs!r}:\n"
            "    err = io.StringIO()\n"
            "    with contextlib.redirect_stderr(err):\n"
            "        rc = main(argv)\n"
            "    print(rc, json.dumps(err.getvalue()))\n")
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    results = [line.split(" ", 1) for line in r.stdout.strip().splitlines()[-2:]]
    for rc, err in results:
        lines = json.loads(err).strip().splitlines()
        assert rc == "2" and len(lines) == 1 and "kick_ros[dist]" in lines[0], err
    assert not (tmp_path / "out").exists() and not (tmp_path / "opt").exists()
