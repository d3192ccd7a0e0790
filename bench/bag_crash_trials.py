"""Crash trials of the bags the project writes: SIGKILL of ``kick run``, and of the
``recorder`` process beside the monitor (the leg's layout), at random instants of a kick.

``python bench/bag_crash_trials.py [--trials N] [--which kick_run,recorder] [--seed S]
[--domain-id D] [--keep DIR] [--out FILE.json]``

Each trial reads the bag as the kill left it, before any recovery
(``read_as_is`` of test/bag_kill_trial.py): rosbags (``AnyReader`` on the folder, with
only the bag's own type definitions) and the mcap reader must both read every message and
agree, the log times must never go back in the file, and ``metadata.yaml`` must list every
topic of the file and count no more than it holds. Then every message an independent
subscriber (this process: :class:`crash_harness.Harness`, with its unique probe messages
on ``/diagnostics`` every 10 ms) saw more than the writer's loss bound (1.25 x the 0.2 s
flush period + 0.1 s of scheduling; widened by any stall of the machine itself inside it,
:meth:`crash_harness.Harness.writer_bound_s`, recorded per trial) before the kill must be
in the bag (from the bag's first message of its publisher on: what a new recorder had not
matched yet it never received; counted per trial as ``late_matched_messages``), compared decoded
by value (:func:`bag_forensics.compare_bag`: CDR padding bytes are not initialised).
Last, ``kick bag recover`` runs and what it changed is counted; it must not change the
messages.

* ``kick_run``: the real ``kick run --plan <default plan> --out DIR`` (lockstep, the
  monitor records in-process), SIGKILLed at a uniform random instant between the first
  non-zero command at the actuators and the end of the kick (measured by one run first).
* ``recorder``: ``sim_node`` (real-time factor 1) and ``monitor`` run throughout; per trial
  a ``recorder`` process (``use_sim_time``) starts a new bag, the optimiser runs the
  default plan, and the recorder is SIGKILLed at a uniform random instant from the first
  non-zero command to 0.5 s after the plan's torque ends (t_f + 0.5 s: so that the kick's
  own 1 kHz messages are older than the loss bound in most trials, and checked). The optimiser's own topics
  are left out of the comparison (a new participant is discovered up to ~1 s late).

Prints one line per trial and the counts; ``--out`` writes them as JSON.
"""
from __future__ import annotations

import argparse
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path
from typing import Any, Callable, Sequence

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(1, str(Path(__file__).resolve().parents[1] / "test"))  # bag_kill_trial
from bag_forensics import compare_bag, is_probe, probe_seqs  # noqa: E402
from crash_harness import (DEFAULT_PLAN, SIM_PARAMS, WRITER_BOUND_S,  # noqa: E402
                           Harness, Void, optimizer_params,
                           wait_kick_start)
from live_harness import BIN, NodeProcess, isolate, wait_for  # noqa: E402

KINDS = ("kick_run", "recorder")
#: The monitor of the recorder trials: its watchdog does not matter to the bag, so it is
#: loose enough that a stall of this loaded machine does not end the kick before the kill.
MONITOR_PARAMS = {"use_sim_time": True, "watchdog_timeout_s": 0.2}
MAX_ATTEMPTS = 10
#: The simulator of the recorder trials stops 1 s of sim time after the kick starts (the
#: stream lasts 0.2 s): a free-running leg would flood every subscriber at 1 kHz until the
#: next trial's reset (seen: this watcher then lagged by seconds and took the previous
#: trial's messages, received late, for new ones the bag had missed).
SIM_STOP_S = 1.0
#: Recorder trials kill up to this long after the plan's torque ends, s: the kick's own
#: 1 kHz messages are then older than the loss bound in most trials, and checked.
AFTER_KICK_S = 0.5


def _first_zero_after(h: Harness, t: float) -> float | None:
    return next((r.t_rx for r in h.since("commands", t) if r.is_zero), None)


def _check(h: Harness, bag: Path, *, t_up: float, t_kill: float, t_start: float,
           matched: Callable[[str, bytes | None], bool] | None,
           probes_up: float | None = None) -> dict[str, Any]:
    """Read ``bag`` as it is, compare it with the watcher, recover it; the trial's record."""
    from kick_ros.bag import recover_bag
    from bag_kill_trial import read_as_is  # test/

    as_is = read_as_is(bag)
    problems = list(as_is.problems)
    msgs = [(topic, data) for topic, _, data in as_is.messages]
    t_end = t_kill
    if as_is.summary:
        # the recording was closed before the kill: it ends with its newest probe
        kept = set(probe_seqs(msgs))
        with h.lock:
            t_end = max((t for t, q in h.probes if q in kept), default=t_up)
    bound, stalled = h.writer_bound_s(t_kill)
    cmp = compare_bag(h, msgs, t_up=t_up, t_kill=t_end, t_start=t_start, matched=matched,
                      probes_up=probes_up, bound_s=bound)
    problems += cmp.problems
    report = recover_bag(bag)
    after = read_as_is(bag)
    if as_is.opens and [m[:2] for m in after.messages] != [m[:2] for m in as_is.messages]:
        problems.append("recover changed the messages")
    if after.problems:
        problems.append(f"after recover: {'; '.join(after.problems)}")
    return {"bag_messages": len(msgs), "opens_as_is": as_is.opens,
            "in_log_order": as_is.in_log_order, "yaml_consistent": as_is.yaml_consistent,
            "closed_with_summary": as_is.summary,
            "checked_probes": cmp.checked_probes, "checked_messages": cmp.checked_messages,
            "late_matched_messages": cmp.late_matched,
            "loss_window_ms": None if as_is.summary else 1e3 * (t_kill - cmp.newest_ok),
            "in_bag_not_seen_by_watcher": cmp.unseen,
            "missing_messages": len(cmp.missing),
            "oldest_missing_s": max((t_end - t for t, _, _ in cmp.missing), default=None),
            "bound_s": bound, "host_stall_in_bound_ms": 1e3 * stalled,
            "recover_status": report.status, "recover_changes": list(report.changes),
            "problems": problems, "loss": bool(problems)}


# ---------------------------------------------------------------------------- kick run
def _kick_run(out: Path, log: Path) -> subprocess.Popen:
    with open(log, "w") as fh:
        return subprocess.Popen([str(BIN / "kick"), "run", "--plan", str(DEFAULT_PLAN),
                                 "--out", str(out)], stdout=fh, stderr=subprocess.STDOUT,
                                env=dict(os.environ, PYTHONUNBUFFERED="1"))


def kick_duration(h: Harness, work: Path) -> float:
    """Wall time of one ``kick run``'s kick: first non-zero command to the disarm zeros, s."""
    t0 = time.monotonic()
    proc = _kick_run(work / "calibration", work / "calibration.log")
    try:
        start = wait_kick_start(h, t0, timeout=120.0)
        end = wait_for(lambda: _first_zero_after(h, start.t_rx), "the end of the kick", 120.0)
        proc.wait(timeout=120.0)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    shutil.rmtree(work / "calibration", ignore_errors=True)
    return end - start.t_rx


def trial_kick_run(h: Harness, rng: random.Random, work: Path, i: int,
                   kick_s: float) -> dict[str, Any]:
    out = work / f"run_{i}"
    for log in (out, work / f"run_{i}.log"):   # a void attempt's, kept beside
        if log.exists():
            log.rename(next(p for k in range(1, 100)
                            if not (p := log.with_name(f"{log.name}.void{k}")).exists()))
    before = h.diagnostics_readers()
    t_start = time.monotonic()
    proc = _kick_run(out, work / f"run_{i}.log")
    try:
        start = wait_kick_start(h, t_start, timeout=120.0)
        # the probes count from the instant the probe writer has matched the run's recorder
        # (discovery can take longer than the kick's start; seen: 0.55 s in the suite)
        kill_at = time.monotonic() + rng.uniform(0.0, kick_s)
        t_matched = time.monotonic() if h.probes_reach_new_reader(before) else None
        while time.monotonic() < kill_at:
            if t_matched is None and h.probes_reach_new_reader(before):
                t_matched = time.monotonic()
            time.sleep(0.001)
        t_kill = time.monotonic()
        exited = proc.poll() is not None
        proc.send_signal(signal.SIGKILL)
    except BaseException:
        proc.kill()
        raise
    finally:
        proc.wait()
    r = {"kind": "kick_run", "kill_after_start_ms": 1e3 * (t_kill - start.t_rx),
         "kill_after_kick_ended": exited or _first_zero_after(h, start.t_rx) is not None,
         "probes_matched_after_start_ms": None if t_matched is None
         else 1e3 * max(0.0, t_matched - start.t_rx)}
    # The run's own messages count from the kick's start (its recorder matched its
    # publishers, all in its process, before). The probes count from the oldest one the bag
    # holds: a reader matches a remote writer when its own process has discovered it, which
    # this watcher does not see (its writer's side matched 2-12 ms into the kick, and a
    # lost discovery packet delays the reader's side until it is sent again: seen, more
    # than 0.5 s in the suite); a crash loses the newest messages, never the oldest. No
    # probe in the bag: none is checked (counted in "probes_unmatched").
    first = _first_probe_in(h, out / out.name)
    r["probe_reader_lag_ms"] = None if first is None or t_matched is None \
        else 1e3 * (first - t_matched)
    r["probes_unmatched"] = first is None
    r.update(_check(h, out / out.name, t_up=start.t_rx, t_kill=t_kill, t_start=t_start,
                    probes_up=t_kill if first is None else first,
                    matched=lambda topic, data: not is_probe(topic, data)))
    return r


def _first_probe_in(h: Harness, bag: Path) -> float | None:
    """When the oldest probe the bag holds was sent (monotonic s), or None."""
    from bag_kill_trial import read_as_is  # test/

    try:
        msgs = read_as_is(bag).messages
    except Exception:                                    # noqa: BLE001 - judged by _check
        return None
    kept = set(probe_seqs([(t, d) for t, _, d in msgs if t == "/diagnostics"]))
    with h.lock:
        return min((t for t, q in h.probes if q in kept), default=None)


# ---------------------------------------------------------------------------- recorder
#: What a recorder must have recorded before a trial's window opens: the simulator's
#: topics (it republishes its held state at 20 Hz) and this watcher's probes.
SIM_TOPICS = ("/clock", "/joint_states", "/toe_force/wrench")


def _recording(bag: Path) -> bool:
    from bag_kill_trial import read_as_is  # test/

    if not (bag / "metadata.yaml").is_file():
        return False
    try:
        msgs = read_as_is(bag).messages
    except Exception:                                    # noqa: BLE001 - not there yet
        return False
    topics = {t for t, _, _ in msgs}
    return all(t in topics for t in SIM_TOPICS) and bool(probe_seqs(
        [(t, d) for t, _, d in msgs if t == "/diagnostics"]))


def trial_recorder(h: Harness, rng: random.Random, work: Path, i: int,
                   t_f: float) -> dict[str, Any]:
    bag = work / f"bag_{i}"
    h.reset_sim()
    t_start = time.monotonic()
    rec = NodeProcess("recorder", {"bag": str(bag), "use_sim_time": True},
                      log=work / f"recorder_{i}.log")
    try:
        # the window opens once the bag holds messages of every publisher compared (the
        # bag reads as it is while recording): a new process on this loaded machine took
        # up to ~10 s to start and match, and what it never got is no loss of the bag's.
        # Polled slowly, and 1 s more: reading the bag here delays this watcher's own
        # callbacks, which must not see old messages as new ones.
        deadline = time.monotonic() + 120.0
        while not _recording(bag):
            if time.monotonic() > deadline:
                raise RuntimeError("the recorder's bag holds no message of the simulator or "
                                   "of the probe after 120 s")
            time.sleep(0.25)
        time.sleep(1.0)
        t_up = time.monotonic()
        opt = NodeProcess("optimizer", optimizer_params(DEFAULT_PLAN),
                          log=work / f"opt_{i}.log")
        try:
            start = wait_kick_start(h, t_up, timeout=120.0)
            time.sleep(rng.uniform(0.0, t_f + AFTER_KICK_S))
            t_kill = time.monotonic()
            rec.kill()
            time.sleep(0.3)
        finally:
            opt.kill()
    except BaseException:
        rec.kill()
        shutil.rmtree(bag, ignore_errors=True)
        raise
    r = {"kind": "recorder", "kill_after_start_ms": 1e3 * (t_kill - start.t_rx)}
    r.update(_check(h, bag, t_up=t_up, t_kill=t_kill, t_start=t_start, matched=None))
    return r


# ---------------------------------------------------------------------------- main
def summarize(results: Sequence[dict[str, Any]], kind: str) -> dict[str, Any]:
    rs = [r for r in results if r["kind"] == kind]
    windows = sorted(r["loss_window_ms"] for r in rs if r["loss_window_ms"] is not None)
    out: dict[str, Any] = {
        "trials": len(rs),
        "opened_as_is": sum(r["opens_as_is"] for r in rs),
        "in_log_order": sum(r["in_log_order"] for r in rs),
        "yaml_consistent": sum(r["yaml_consistent"] for r in rs),
        "closed_before_kill": sum(r["closed_with_summary"] for r in rs),
        "losses": sum(r["loss"] for r in rs),
        "checked_probes": sum(r["checked_probes"] for r in rs),
        "checked_messages": sum(r["checked_messages"] for r in rs),
        "bag_messages": sum(r["bag_messages"] for r in rs),
        "recover_changes": dict(Counter(c.split(":")[0] for r in rs
                                        for c in r["recover_changes"])),
        "problems": [p for r in rs for p in r["problems"]]}
    if windows:
        out["loss_window_ms"] = {"min": windows[0], "median": windows[len(windows) // 2],
                                 "max": windows[-1]}
    lags = sorted(r["probe_reader_lag_ms"] for r in rs if r.get("probe_reader_lag_ms") is not None)
    if kind == "kick_run":
        out["probes_unmatched"] = sum(r.get("probes_unmatched", False) for r in rs)
        out["probe_reader_lag_ms"] = None if not lags else {
            "min": lags[0], "median": lags[len(lags) // 2], "max": lags[-1]}
    oldest = [r["oldest_missing_s"] for r in rs if r.get("oldest_missing_s") is not None]
    out["oldest_missing_s"] = max(oldest, default=None)
    out["missing_messages"] = sum(r.get("missing_messages", 0) for r in rs)
    out["load_average_1min"] = [min((r["load_average_1min"] for r in rs), default=None),
                                max((r["load_average_1min"] for r in rs), default=None)]
    return out


def run(*, trials: int, seed: int, which: Sequence[str], domain_id: int,
        keep: Path | None = None, kick_s: float | None = None,
        progress: Callable[[str], None] = print) -> dict[str, Any]:
    """Run ``trials`` trials of each kind in ``which``; the results (see module doc).
    ``kick_s``: the kill window of ``kick_run`` trials, s (default: measured by a run)."""
    from kick_ros.core.plan import load_plan

    isolate(domain_id)
    rng = random.Random(seed)
    t_f = float(load_plan(DEFAULT_PLAN).t_f)
    work = keep if keep is not None else Path(tempfile.mkdtemp(prefix="kick_bag_crash_"))
    work.mkdir(parents=True, exist_ok=True)
    h = Harness()
    procs: dict[str, NodeProcess] = {}
    results: list[dict[str, Any]] = []
    voids: Counter = Counter()
    extra: dict[str, Any] = {}
    t0 = time.monotonic()
    try:
        time.sleep(1.0)                                   # the watcher's discovery
        for kind in which:
            if kind == "kick_run":
                if kick_s is None:
                    kick_s = kick_duration(h, work)
                    progress(f"kick run: the kick takes {kick_s:.2f} s of wall time here")
                extra["kick_run_kill_window_s"] = kick_s
            else:
                procs["sim"] = NodeProcess("sim_node", dict(SIM_PARAMS, stop_time_s=SIM_STOP_S),
                                           log=work / "sim.log")
                procs["monitor"] = NodeProcess("monitor", MONITOR_PARAMS,
                                               log=work / "monitor.log")
                wait_for(lambda: h.diag("kick_ros/monitor", t0), "the monitor", 60.0)
            for i in range(trials):
                for attempt in range(MAX_ATTEMPTS):
                    h.forget_before(time.monotonic() - 60.0)
                    try:
                        r = (trial_kick_run(h, rng, work, i, kick_s) if kind == "kick_run"
                             else trial_recorder(h, rng, work, i, t_f))
                        break
                    except Void as exc:
                        voids[kind] += 1
                        progress(f"{kind} trial {i + 1}: void ({exc}), again")
                else:
                    raise RuntimeError(f"{kind} trial {i + 1}: void {MAX_ATTEMPTS} times")
                r["load_average_1min"] = os.getloadavg()[0]
                results.append(r)
                progress(f"{kind} trial {i + 1}/{trials}: killed {r['kill_after_start_ms']:.0f}"
                         f" ms into the kick, {r['bag_messages']} messages, opens as is "
                         f"{r['opens_as_is']}, in log order {r['in_log_order']}, yaml "
                         f"{'consistent' if r['yaml_consistent'] else 'INCONSISTENT'}, "
                         f"{r['checked_probes']} probes + {r['checked_messages']} messages "
                         f"checked, recover: {'; '.join(r['recover_changes']) or 'nothing'}"
                         f"{'' if not r['problems'] else ' -- ' + '; '.join(r['problems'])}")
            for name in ("optimizer", "monitor", "sim"):
                if name in procs:
                    procs.pop(name).stop()
    finally:
        for p in procs.values():
            p.stop()
        h.close()
        if keep is None:
            shutil.rmtree(work, ignore_errors=True)
    out: dict[str, Any] = {
        "command": "python bench/bag_crash_trials.py " + " ".join(sys.argv[1:]),
        "seed": seed, "writer_bound_s": WRITER_BOUND_S, "which": list(which),
        "wall_time_s": time.monotonic() - t0, "load_average_1_5_15": list(os.getloadavg()),
        "void_attempts": dict(voids), **extra}
    for kind in which:
        out[kind] = summarize(results, kind)
    out["trials"] = results
    return out


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=20, help="trials of each kind")
    parser.add_argument("--which", default=",".join(KINDS),
                        help=f"comma-separated kinds: {', '.join(KINDS)}")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--domain-id", type=int, default=11)
    parser.add_argument("--keep", type=Path, default=None,
                        help="keep the bags and the processes' logs in this folder")
    parser.add_argument("--out", type=Path, default=None, help="write the results as JSON")
    args = parser.parse_args(argv)
    which = [k.strip() for k in args.which.split(",") if k.strip()]
    bad = [k for k in which if k not in KINDS]
    if bad or args.trials < 1:
        parser.exit(2, f"bag_crash_trials: error: "
                       f"{'unknown kind ' + ', '.join(bad) if bad else '--trials must be >= 1'}\n")
    print(f"load average {os.getloadavg()[0]:.2f} (2 cores shared with other jobs)")
    out = run(trials=args.trials, seed=args.seed, which=which, domain_id=args.domain_id,
              keep=args.keep)
    for kind in which:
        s = out[kind]
        print(f"{kind}: {s['trials']} trials: opened as is in rosbags and mcap {s['opened_as_is']}"
              f"/{s['trials']}, log times in order {s['in_log_order']}/{s['trials']}, "
              f"metadata.yaml consistent {s['yaml_consistent']}/{s['trials']}, "
              f"messages older than {WRITER_BOUND_S:g} s lost in {s['losses']} "
              f"({s['missing_messages']} of {s['checked_messages']} messages, probes "
              f"included; oldest missing {s['oldest_missing_s']} s before the kill); "
              f"newest kept before the kill {s.get('loss_window_ms')} ms; recover: "
              f"{s['recover_changes']}; load {s['load_average_1min']}")
    print(f"load average at the end {out['load_average_1_5_15']}")
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(out, indent=2) + "\n")
        print(f"wrote {args.out}")
    return 1 if any(out[k]["losses"] or out[k]["opened_as_is"] < out[k]["trials"]
                    for k in which) else 0


if __name__ == "__main__":
    raise SystemExit(main())
