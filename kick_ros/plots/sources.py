"""Load a SOURCE into :class:`~kick_ros.plots.data.KickData`: a plan file (simulated here),
a run folder of ``kick run`` / ``kick optimize``, a recorded bag, or history CSVs.

What a SOURCE is, by what is at the path:

* a ``.yaml``/``.yml``/``.json`` file: a plan (model.md format), simulated offline;
* a ``.csv`` file: one optimiser history;
* a ``.mcap`` file, a bag's ``metadata.yaml``, or a folder holding either: a bag;
* any other folder: a run folder, read for ``plan.yaml``, ``summary.json``, a bag
  subfolder and ``history.csv`` (also ``*/history.csv``, one per seed); a ``kick run``
  folder without a history borrows the one of the optimiser folder its summary names
  (``optimizer.plan_source``), so its report shows the convergence too.

A plan is simulated at 200 kHz from 0 to the horizon, and once more, densely, over the
impact (an impact lasts well under a millisecond), so Fig. 8 resolves it.
"""
from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from kick_ros.core.json_values import read_json
from kick_ros.core.plan_source import PlanSource
from kick_ros.core.params import RobotParams
from kick_ros.core.plan import KickPlan, load_plan
from kick_ros.core.simulate import KickResult, Trajectory, simulate

from .bag_source import load_recording
from .data import History, KickData, KickSeries, Signal
from .errors import MissingDataError, SourceError
from .convergence import natural_key
from .history import load_history

__all__ = ["load_source", "simulate_series", "is_bag", "find_bag", "SAMPLE_RATE_HZ",
           "PLAN_FILE", "SUMMARY_FILE", "HISTORY_FILE"]

#: Sample rate of the offline simulation behind every figure of a plan, Hz.
SAMPLE_RATE_HZ = 200_000.0
#: Contacts shorter than this (s) are simulated a second time, densely, for the zoom.
_SHORT_CONTACT_S = 5e-3
#: Samples wanted across the zoomed impact; samples allowed in the dense re-run.
_ZOOM_SAMPLES = 1000
_ZOOM_MAX_SAMPLES = 200_000
#: Half-width of the zoom around the peak of a long contact, s.
_PEAK_HALF_WINDOW_S = 1e-3
PLAN_FILE = "plan.yaml"
SUMMARY_FILE = "summary.json"
HISTORY_FILE = "history.csv"
RESULT_FILE = "result.json"  # kick optimize's summary of the optimisation
_PLAN_SUFFIXES = (".yaml", ".yml", ".json")


def is_bag(path: Path) -> bool:
    """A bag folder (``metadata.yaml`` of rosbag2, or ``.mcap`` files) or an ``.mcap`` file."""
    if path.is_file():
        return path.suffix == ".mcap"
    if not path.is_dir():
        return False
    if any(path.glob("*.mcap")):
        return True
    meta = path / "metadata.yaml"
    if meta.is_file():
        try:
            return "rosbag2_bagfile_information" in meta.read_text(encoding="utf-8")
        except OSError:
            return False
    return False


def find_bag(run_dir: Path) -> tuple[Path | None, list[Path]]:
    """The bag of a run folder (a subfolder that is a bag) and every candidate found."""
    found = sorted(p for p in run_dir.iterdir() if p.is_dir() and is_bag(p))
    return (found[0] if found else None), found


def _series_from_trajectory(traj: Trajectory, label: str) -> tuple[Signal, Signal, Signal,
                                                                   Signal, Signal]:
    return (Signal(traj.t, traj.z), Signal(traj.t, traj.tau), Signal(traj.t, traj.f_N),
            Signal(traj.t, traj.reactions), Signal(traj.t, np.column_stack([traj.G_y,
                                                                            traj.dG_y])))


def _merge(a: Signal, b: Signal | None) -> Signal:
    if b is None or len(b) == 0:
        return a
    t = np.concatenate([a.t, b.t])
    y = np.concatenate([a.y, b.y])
    order = np.argsort(t, kind="stable")
    t, y = t[order], y[order]
    keep = np.concatenate([[True], np.diff(t) > 0.0])
    return Signal(t[keep], y[keep])


def simulate_series(plan: KickPlan, params: RobotParams, *, horizon: float = 0.2,
                    sample_rate_hz: float = SAMPLE_RATE_HZ) -> tuple[KickResult, KickSeries]:
    """Simulate ``plan`` densely (and its impact more densely) for figures.

    Returns the result of the dense run and the series: posture, torque, f_N (main and
    impact samples merged), the impact zoom, reactions, G_y and dG_y.
    """
    result = simulate(plan, params, horizon=horizon, sample_rate_hz=sample_rate_hz)
    traj = result.trajectory
    assert traj is not None
    posture, torque, force, reactions, cog = _series_from_trajectory(traj, "simulated")
    impact: Signal | None = None
    window = None
    if result.takeoff and result.contact_start is not None and result.contact_end is not None:
        window = (float(result.contact_start), float(result.contact_end))
    if window is not None and window[1] - window[0] < _SHORT_CONTACT_S:
        d = window[1] - window[0]
        pad = max(0.5 * d, 20e-6)
        w0, w1 = max(0.0, window[0] - pad), min(horizon, window[1] + pad)
        rate = min(max(_ZOOM_SAMPLES / (w1 - w0), sample_rate_hz), _ZOOM_MAX_SAMPLES / w1)
        if rate > sample_rate_hz:
            dense = simulate(plan, params, horizon=w1, sample_rate_hz=rate).trajectory
            assert dense is not None
            _, _, dforce, dreact, _ = _series_from_trajectory(dense, "simulated")
            impact = dforce.window(w0, w1)
            force = _merge(force, impact)
            reactions = _merge(reactions, dreact.window(w0, w1))
        else:
            impact = force.window(w0, w1)
    elif np.any(force.y > 0.0):
        if window is not None:
            inside = force.window(*window)
            k = int(np.argmax(inside.y))
            tp = float(inside.t[k])
        else:
            tp = float(force.t[int(np.argmax(force.y))])
        impact = force.window(tp - _PEAK_HALF_WINDOW_S, tp + _PEAK_HALF_WINDOW_S)
    series = KickSeries(label="simulated", posture=posture, torque=torque, torque_is_step=False,
                        normal_force=force, impact=impact, reactions=reactions, cog=cog,
                        takeoff_time=result.takeoff_time, takeoff_velocity=result.takeoff_velocity,
                        contact_window=window)
    return result, series


def _read_summary(path: Path) -> dict[str, Any]:
    doc = read_json(path, SourceError, "run summary")
    if not isinstance(doc, dict):
        raise SourceError(f"{path}: run summary must be a JSON object, got {type(doc).__name__}")
    return doc


def _documents(folder: Path) -> dict[str, dict[str, Any]]:
    """JSON files of a run folder shown in a report's settings (summary, optimiser result)."""
    docs = {}
    for name in (SUMMARY_FILE, RESULT_FILE):
        if (folder / name).is_file():
            docs[name] = _read_summary(folder / name)
    return docs


def _histories(folder: Path) -> list[History]:
    paths = []
    if (folder / HISTORY_FILE).is_file():
        paths.append(folder / HISTORY_FILE)
    paths += sorted((p for p in folder.glob(f"*/{HISTORY_FILE}") if p.is_file()),
                    key=lambda p: natural_key(p.parent.name))  # seed2 before seed10
    return [load_history(p) for p in paths]


def optimiser_folder(summary: dict[str, Any]) -> Path | None:
    """The optimiser's result folder a ``kick run`` summary names
    (``optimizer.plan_source``, a :class:`kick_ros.core.plan_source.PlanSource` record), if
    it exists."""
    opt = summary.get("optimizer")
    source = PlanSource.from_json_dict(opt.get("plan_source") if isinstance(opt, dict) else None)
    return source.result_folder() if source is not None else None


def _run_histories(folder: Path, summary: dict[str, Any]) -> tuple[list[History], list[str]]:
    """A run folder's histories; without one of its own, the history of the optimiser
    cache entry its plan came from (``kick run`` leaves it there), with a note saying so."""
    histories = _histories(folder)
    if histories:
        return histories, []
    cached = optimiser_folder(summary)
    if cached is not None and (cached / HISTORY_FILE).is_file():
        hist = load_history(cached / HISTORY_FILE, label="optimiser (cache)")
        return [hist], [f"{folder}: convergence from the optimiser's folder {cached}"]
    return [], []


def load_source(path: str | os.PathLike[str], *, params: RobotParams | None = None,
                horizon: float = 0.2) -> KickData:
    """Read a SOURCE (see the module docstring) and simulate its plan if it has one.

    Raises:
        SourceError: nothing at ``path``, or nothing recognisable.
        PlanError: an unreadable or invalid plan file.
        BagNotFoundError, BagFormatError: a bag that cannot be read (e.g. truncated).
        MissingDataError: a bag without the kick's topics; a run folder without any of
            plan, bag and history.
        HistoryError: a malformed history CSV.
    """
    path = Path(path)
    params = params or RobotParams()
    if not (horizon > 0.0 and math.isfinite(horizon)):
        raise SourceError(f"horizon: must be a positive number of seconds, got {horizon}")
    if not path.exists():
        raise SourceError(f"{path}: no such file or folder (expected a plan file, a run "
                          "folder, a bag or a history CSV)")
    if path.is_file() and path.name == "metadata.yaml" and is_bag(path.parent):
        path = path.parent
    if is_bag(path):
        return _from_bag(path, params)
    if path.is_file():
        if path.suffix == ".csv":
            hist = load_history(path)
            return KickData(name=path.stem, source=path, kind="history", params=params,
                            histories=(hist,))
        if path.suffix in _PLAN_SUFFIXES:
            return _from_plan(path, params, horizon)
        raise SourceError(f"{path}: not a plan (.yaml/.yml/.json), bag (.mcap), history "
                          "(.csv) or run folder")
    return _from_run(path, params, horizon)


def _from_plan(path: Path, params: RobotParams, horizon: float) -> KickData:
    plan = load_plan(path)
    result, series = simulate_series(plan, params, horizon=horizon)
    warnings = []
    if not result.takeoff:
        warnings.append(f"{path}: the simulated kick does not take off within {horizon:g} s")
    name = path.parent.resolve().name if path.stem == "plan" and path.parent.resolve().name \
        else path.stem  # DIR/plan.yaml of kick optimize / kick run: the folder names it
    return KickData(name=name, source=path, kind="plan", params=params, plan=plan,
                    result=result, predicted=series, warnings=tuple(warnings),
                    documents=_documents(path.parent) if path.stem == "plan" else {})


def _from_bag(path: Path, params: RobotParams) -> KickData:
    rec, warnings = load_recording(path, params=params)
    name = path.stem if path.is_file() else path.name
    return KickData(name=name, source=path, kind="bag", params=params, recording=rec,
                    warnings=tuple(warnings))


def _from_run(path: Path, params: RobotParams, horizon: float) -> KickData:
    plan_path = path / PLAN_FILE
    summary_path = path / SUMMARY_FILE
    bag, bags = find_bag(path)
    histories = _histories(path)
    if not plan_path.is_file() and bag is None and not histories:
        raise MissingDataError(f"{path}: not a run folder: no {PLAN_FILE}, no bag subfolder and "
                               f"no {HISTORY_FILE}")
    if not plan_path.is_file() and bag is None:  # a folder of optimiser runs (seeds)
        return KickData(name=path.resolve().name, source=path, kind="history", params=params,
                        summary=_read_summary(summary_path) if summary_path.is_file() else {},
                        histories=tuple(histories), documents=_documents(path))
    warnings: list[str] = []
    plan = result = predicted = None
    if plan_path.is_file():
        plan = load_plan(plan_path)
        result, predicted = simulate_series(plan, params, horizon=horizon)
    else:
        warnings.append(f"{path}: no {PLAN_FILE}; no prediction to compare with")
    summary = _read_summary(summary_path) if summary_path.is_file() else {}
    if not histories:
        histories, notes = _run_histories(path, summary)
        warnings += notes
    rec = None
    if bag is not None:
        if len(bags) > 1:
            warnings.append(f"{path}: {len(bags)} bags found; using {bag.name}")
        rec, bag_warnings = load_recording(bag, params=params)
        warnings += bag_warnings
    return KickData(name=path.resolve().name, source=path, kind="run", params=params, plan=plan,
                    result=result, predicted=predicted, recording=rec, summary=summary,
                    histories=tuple(histories), warnings=tuple(warnings),
                    documents=_documents(path))
