"""Crash trials: SIGKILL the optimiser, the simulator or the monitor at random points of a kick.

``python bench/crash_trials.py [--trials N] [--seed S] [--which optimizer,sim,monitor]
[--rt-priority P] [--watchdog-ms MS] [--keep DIR] [--out FILE]``

The real executables run in separate processes on an isolated ``ROS_DOMAIN_ID``
(localhost discovery): ``sim_node`` (real-time factor 1, 1 kHz), ``optimizer``
(``plan_file`` = the package's default plan, sim time, arms the monitor itself) and the
monitor -- the real :class:`~kick_ros.nodes.monitor_node.MonitorNode` under
:func:`~kick_ros.nodes.common.run_node`, recording the contract's topics with the
package's recorder (:mod:`kick_ros.nodes.bag_recorder`) into a bag, started as
``python bench/crash_trials.py _monitor --bag DIR --ros-args ...`` because the
``monitor`` executable has no recording option. This process watches, as the actuators
and a second recorder would: ``/effort_controller/commands`` (with DDS source times),
``/joint_states`` (the applied effort), ``/diagnostics`` and every recorded topic raw.

Each trial waits for the kick to start (the first non-zero command at the actuators),
sleeps a random time within the plan's torque (0 to t_f), and SIGKILLs one process:

* optimizer: the motors must see zero torque within the watchdog time: measured from the
  last good command to the first zero on the monitor's publish times (DDS source
  timestamps; also at this process and from the kill), against ``watchdog_timeout_s`` +
  one check period; the simulator's applied effort must be zero after that; the monitor
  must report ``stale commands``. A trial that misses is a loss.
* sim: ``/clock`` stops, so the optimiser (on sim time) stops streaming; the monitor must
  cut (zeros within the watchdog time + one check period) and stay up.
* monitor: nothing sends zeros any more (the process that would is gone): the simulator's
  own command timeout (``command_timeout_s``, 50 ms, as a motor driver's) must drop a
  held non-zero torque; measured from the last command to the first zero effort in
  ``/joint_states``, both at this watcher; a torque still on 0.4 s after the kill is a
  loss. The bag
  must be readable as it is (rosbags and the mcap reader agreeing), or after ``kick bag
  recover``; every message this process published more than the writer's bound before
  the kill (1.25 x the 0.2 s flush period, + 0.1 s for scheduling) must be in it: a
  *probe*, a ``crash_watcher/probe`` status on ``/diagnostics`` with a sequence number
  every 10 ms (unique messages; the contract's idle messages repeat byte for byte), and
  and every contract message seen here from the simulator or the monitor itself, as many
  times as seen (the bag, opened earlier, may hold more copies, never fewer); every
  message in it must decode, and no probe may be in it that was not sent (nothing
  corrupted). Messages are compared decoded (by ``repr`` of the message): the CDR bytes
  of one message differ by path (1169 bytes in the monitor's own bag, 1172-1176 here) and
  their alignment padding is not initialised (the same status re-sent carries different
  padding bytes, and so does ``serialize_message`` of one decoded message twice; a
  comparison of bytes, even re-serialised, found 9 diagnostics "missing" in 40 bags that
  were all there). A missing or altered message is a loss.

A trial in which the monitor had already cut before the kill (the live 10 ms watchdog
tripped on a stall of this loaded machine, or the arm reply reached the optimiser after
the monitor's ``arm_timeout_s``) measures nothing about the kill: it is *void*, counted
and repeated (up to 20 times; then the trial is counted as abandoned). ``--rt-priority P``
runs the monitor under ``chrt -f P``; ``--watchdog-ms`` sets its timeout; ``--transport udp``
runs every process on Fast DDS's UDP transport only (no shared memory; needs the SUBNET
discovery range: ``live_harness.isolate``); ``--keep DIR``
keeps the node logs, the failed bags and what this watcher saw beside them.

Prints one line per trial and the totals; writes ``results/reliability/crash_trials.json``.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import pickle
import random
import shutil
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path
from typing import Any, Sequence

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bag_forensics import read_bag_both, compare_bag  # noqa: E402
from crash_harness import (DEFAULT_PLAN, SIM_PARAMS, WRITER_BOUND_S, Harness, Void,  # noqa: E402
                           first_zero_after, kill_at_random, optimizer_params, wait_kick_start,
                           zero_after_kill)
from live_harness import ROOT, NodeProcess, isolate, wait_for  # noqa: E402

WATCHDOG_S = 0.010                 # the monitor's default watchdog_timeout_s (--watchdog-ms)
CHECK_PERIOD_S = 0.001             # the monitor's default check_period_s
KEEP = False                       # keep failed bags (--keep)
UDP_ONLY = False                   # Fast DDS over UDP only (--transport udp)
RT_PRIORITY = 0                    # chrt -f for the monitor (--rt-priority); 0 = normal
NICE = 0                           # nice -n for the monitor (--nice); 0 = normal
SETTLE_S = 2.0                     # discovery settling before a monitor trial's window
MAX_ATTEMPTS = 20                  # tries per trial while the monitor cuts before the kill



MONITOR_PARAMS = {"use_sim_time": True, "watchdog_timeout_s": WATCHDOG_S}


def _monitor_child(bag: Path, args: Sequence[str]) -> int:
    """The monitor with the package's recorder: ``run_node`` over ``MonitorNode``."""
    from kick_ros.nodes.bag_recorder import recorder_factory
    from kick_ros.nodes.common import run_node
    from kick_ros.nodes.monitor_node import MonitorNode

    return run_node(lambda: MonitorNode(recorder_factory=recorder_factory(bag)),
                    ["crash_monitor", *args])


def start_monitor(bag: Path, log: Path) -> NodeProcess:
    return NodeProcess(str(Path(__file__).resolve()), MONITOR_PARAMS, log=log,
                       extra_args=["_monitor", "--bag", str(bag)], python=True,
                       rt_priority=RT_PRIORITY, nice=NICE)


# ---------------------------------------------------------------------------- the trials
def trial_optimizer(h: Harness, rng: random.Random, t_f: float, work: Path, i: int) -> dict:
    h.reset_sim()
    t0 = time.monotonic()
    opt = NodeProcess("optimizer", optimizer_params(DEFAULT_PLAN), log=work / f"opt_{i}.log")
    try:
        start = wait_kick_start(h, t0)
        t_kill, t_kill_wall = kill_at_random(h, rng, t_f, start, opt)
        zero = zero_after_kill(h, start, t_kill_wall)
    finally:
        opt.kill()
    cmds = [r for r in h.since("commands", start.t_rx) if r.t_rx <= zero.t_rx]
    good = [r for r in cmds if not r.is_zero]
    last = good[-1]
    diag = wait_for(lambda: h.diag("kick_ros/monitor", zero.t_rx - 0.05,
                                   lambda v: v.get("state") == "FAULT"), "the monitor's fault", 5.0)
    # The simulator's applied effort: the first joint state after the zeros with 0 effort
    # (its arrival here includes this process's own scheduling delay).
    try:
        js_zero = wait_for(lambda: next((e for e in h.since("efforts", zero.t_rx)
                                         if all(v == 0.0 for v in e[2])), None),
                           "a joint state with zero effort", 2.0)
    except RuntimeError:
        js_zero = None
    reason = diag[3].get("fault_reason", "")
    out = {"killed": "optimizer", "kill_after_start_ms": 1e3 * (t_kill - start.t_rx),
           "commands_before_kill": len(good),
           "last_good_to_zero_ms": 1e3 * (zero.t_src - last.t_src),
           "last_good_to_zero_at_actuators_ms": 1e3 * (zero.t_rx - last.t_rx),
           "kill_to_zero_ms": 1e3 * (zero.t_rx - t_kill),
           "sim_effort_zero_after_last_good_ms":
               None if js_zero is None else 1e3 * (js_zero[0] - last.t_rx),
           "fault_reason": reason}
    limit = 1e3 * (WATCHDOG_S + CHECK_PERIOD_S)
    out["within_watchdog_plus_period"] = out["last_good_to_zero_ms"] <= limit
    out["sim_effort_zero"] = js_zero is not None
    out["loss"] = loss_of(out)
    return out


def trial_sim(h: Harness, rng: random.Random, t_f: float, work: Path, i: int,
              procs: dict) -> dict:
    h.reset_sim()                                        # the plan's posture, at rest
    t0 = time.monotonic()
    opt = NodeProcess("optimizer", optimizer_params(DEFAULT_PLAN), log=work / f"opt_s{i}.log")
    killed = False
    try:
        start = wait_kick_start(h, t0)
        t_kill, t_kill_wall = kill_at_random(h, rng, t_f, start, procs["sim"])
        killed = True
        zero = zero_after_kill(h, start, t_kill_wall)
        diag = wait_for(lambda: h.diag("kick_ros/monitor", zero.t_rx - 0.05,
                                       lambda v: v.get("state") == "FAULT"),
                        "the monitor's fault", 5.0)
        good = [r for r in h.since("commands", start.t_rx) if r.t_rx <= zero.t_rx
                and not r.is_zero]
        last = good[-1]
        time.sleep(0.2)
        monitor_alive = procs["monitor"].alive()
        optimizer_alive = opt.alive()
    finally:
        opt.kill()
        if killed:
            procs["sim"] = NodeProcess("sim_node", SIM_PARAMS, log=work / f"sim_{i + 1}.log")
    reason = diag[3].get("fault_reason", "")
    out = {"killed": "sim", "kill_after_start_ms": 1e3 * (t_kill - start.t_rx),
           "last_good_to_zero_ms": 1e3 * (zero.t_src - last.t_src),
           "kill_to_zero_ms": 1e3 * (zero.t_rx - t_kill), "fault_reason": reason,
           "monitor_alive": monitor_alive, "optimizer_alive": optimizer_alive}
    out["within_watchdog_plus_period"] = \
        out["last_good_to_zero_ms"] <= 1e3 * (WATCHDOG_S + CHECK_PERIOD_S)
    out["loss"] = loss_of(out)
    return out


#: The monitor's cuts that answer a dead optimiser or simulator: the watchdog, or the
#: budget when the held command spends it first (its clock is sim time: the simulator
#: keeps integrating the held torque after the optimiser dies).
CUT_REASONS = ("stale commands", "budget exhausted")


def loss_of(r: dict) -> bool:
    """A trial's verdict from its record (also used by ``--resummarize``)."""
    if r["killed"] == "monitor":
        return bool(r["problems"])
    late = r["last_good_to_zero_ms"] > 1e3 * (WATCHDOG_S + CHECK_PERIOD_S)
    bad = r["fault_reason"] not in CUT_REASONS or late
    if r["killed"] == "optimizer":
        return bad or not r.get("sim_effort_zero", r.get("sim_effort_zero_after_last_good_ms")
                                is not None)
    return bad or not r["monitor_alive"]


def trial_monitor(h: Harness, rng: random.Random, t_f: float, work: Path, i: int,
                  procs: dict) -> dict:
    from kick_ros.bag import recover_bag

    bag = work / f"bag_{i}"
    h.reset_sim()
    t_start = time.monotonic()           # the bag can hold nothing older than its monitor
    mon = start_monitor(bag, work / f"mon_{i}.log")
    t0 = time.monotonic()
    wait_for(lambda: h.diag("kick_ros/monitor", t0), "the monitor's diagnostics", 60.0)
    # Let discovery settle: the recorder's new subscriptions must match every publisher
    # (and this watcher the new monitor's publishers) before the compared window opens.
    time.sleep(SETTLE_S)
    t_up = time.monotonic()
    opt = NodeProcess("optimizer", optimizer_params(DEFAULT_PLAN), log=work / f"opt_m{i}.log")
    try:
        start = wait_kick_start(h, t0)
        time.sleep(rng.uniform(0.0, t_f))
        cut_before_kill = first_zero_after(h, start.t_rx) is not None
        t_kill = time.monotonic()
        mon.kill()
        time.sleep(0.5)                                  # what does the leg do now?
    except BaseException as exc:
        mon.kill()
        shutil.rmtree(bag, ignore_errors=True)
        if isinstance(exc, Void) and "did not start" in str(exc):
            # The new monitor got nothing from the running simulator (see wait_kick_start):
            # a fresh simulator for the next attempt.
            procs["sim"].stop()
            procs["sim"] = NodeProcess("sim_node", SIM_PARAMS, log=work / f"sim_m{i}.log")
        raise
    finally:
        opt.kill()
    # The simulator without its monitor.
    cmds = [r for r in h.since("commands", start.t_rx) if r.t_rx <= t_kill]
    last_cmd = cmds[-1].data if cmds else None
    # Its own command timeout must drop a held non-zero torque: the first zero effort
    # after the last command (efforts are the torque over the period just ended).
    zero_ms = None
    if last_cmd is not None and any(last_cmd):
        zero = next((e for e in h.since("efforts", cmds[-1].t_rx) if not any(e[2])), None)
        zero_ms = None if zero is None else 1e3 * (zero[0] - cmds[-1].t_rx)
    held_effort = list(after[-1][2]) if (after := h.since("efforts", t_kill + 0.4)) else None

    def sim_timeouts(t0: float, t1: float) -> int | None:
        d = [x for x in h.since("diags", t0) if x[0] <= t1 and x[1] == "kick_ros/sim_node"]
        return int(d[-1][3]["command_timeouts"]) if d and "command_timeouts" in d[-1][3] else None
    before, later = sim_timeouts(0.0, t_kill), sim_timeouts(t_kill, math.inf)
    tripped = None if before is None or later is None else later - before
    problems: list[str] = []
    if last_cmd is not None and any(last_cmd) and zero_ms is None:
        problems.append(f"the simulator kept {list(last_cmd)} N m after the monitor died")
    # The bag.
    try:
        msgs = read_bag_both(bag)
        readable_as_is = True
    except Exception as exc:                             # noqa: BLE001 - any reader failure
        readable_as_is = False
        problems_before = f"not readable as is: {type(exc).__name__}: {exc}"
        try:
            recover_bag(bag)
            msgs = read_bag_both(bag)
        except Exception as exc2:                        # noqa: BLE001
            problems.append(f"{problems_before}; after recover: {exc2}")
            msgs = []
    report = None
    if readable_as_is:
        report = recover_bag(bag)                        # completes the summary; no change
        if Counter(read_bag_both(bag)) != Counter(msgs):
            problems.append("recover changed the messages")
    cmp = compare_bag(h, msgs, t_up=t_up, t_kill=t_kill, t_start=t_start)
    problems += cmp.problems
    checked, old, newest_ok, unseen, missing = (cmp.checked_probes, cmp.checked_messages,
                                                cmp.newest_ok, cmp.unseen, cmp.missing)
    out = {"killed": "monitor", "kill_after_start_ms": 1e3 * (t_kill - start.t_rx),
           "bag_messages": len(msgs), "readable_as_is": readable_as_is,
           "recovered": not readable_as_is and not problems,
           "checked_probes": checked, "checked_messages": old,
           "loss_window_ms": 1e3 * (t_kill - newest_ok),
           "in_bag_not_seen_by_watcher": unseen,
           "last_command_seen": last_cmd, "sim_effort_zero_after_last_command_ms": zero_ms,
           "sim_command_timeouts_after_kill": tripped,
           "sim_effort_0_4_s_after_kill": held_effort,
           "monitor_cut_before_kill": cut_before_kill,
           "problems": problems, "loss": bool(problems)}
    if report is not None:
        out["recover_status"] = report.status
    if problems and KEEP:
        # what the watcher saw in the window, for a look at the bag beside it
        with open(work / f"watcher_{i}.pkl", "wb") as fh:
            pickle.dump({"t_kill": t_kill, "t_up": t_up, "missing": [
                (t - t_kill, topic, data) for t, topic, data in missing],
                "raw": [(t - t_kill, topic, data) for t, topic, data in h.since("raw", t_up)]},
                fh)
    else:
        shutil.rmtree(bag, ignore_errors=True)
    return out


# ---------------------------------------------------------------------------- main
def run(*, trials: int, seed: int, which: Sequence[str], domain_id: int,
        watchdog_s: float = WATCHDOG_S, rt_priority: int = 0, keep: Path | None = None,
        checkpoint=None, progress=print) -> dict[str, Any]:
    from kick_ros.core.plan import load_plan

    global WATCHDOG_S, RT_PRIORITY, KEEP
    WATCHDOG_S, RT_PRIORITY, KEEP = watchdog_s, rt_priority, keep is not None
    MONITOR_PARAMS["watchdog_timeout_s"] = watchdog_s
    isolate(domain_id, udp_only=UDP_ONLY)
    rng = random.Random(seed)
    t_f = float(load_plan(DEFAULT_PLAN).t_f)
    if keep is not None:
        keep.mkdir(parents=True, exist_ok=True)
    work = keep if keep is not None else Path(tempfile.mkdtemp(prefix="kick_crash_trials_"))
    h = Harness()
    procs: dict[str, NodeProcess] = {}
    results: list[dict] = []
    voids: Counter = Counter()
    abandoned: Counter = Counter()
    void_reasons: dict[str, Counter] = {k: Counter() for k in which}
    t_start = time.monotonic()
    try:
        procs["sim"] = NodeProcess("sim_node", SIM_PARAMS, log=work / "sim_0.log")
        for kind in which:
            if kind in ("optimizer", "sim"):
                t_mon = time.monotonic()
                procs["monitor"] = start_monitor(work / f"bag_{kind}", work / f"mon_{kind}.log")
                # As in a monitor trial: this watcher must have matched the new monitor's
                # publishers, or it misses the first kick's start (seen: a 30 s void).
                wait_for(lambda: h.diag("kick_ros/monitor", t_mon), "the monitor's diagnostics",
                         60.0)
                time.sleep(SETTLE_S)
            for i in range(trials):
                for attempt in range(MAX_ATTEMPTS):
                    h.forget_before(time.monotonic() - 60.0)
                    try:
                        if kind == "optimizer":
                            r = trial_optimizer(h, rng, t_f, work, i)
                        elif kind == "sim":
                            r = trial_sim(h, rng, t_f, work, i, procs)
                        else:
                            r = trial_monitor(h, rng, t_f, work, i, procs)
                        break
                    except Void as exc:
                        voids[kind] += 1
                        void_reasons[kind][str(exc)] += 1
                        progress(f"{kind} trial {i + 1}: void ({exc}), again")
                else:
                    # Every attempt stalled before the kill (a very loaded machine): no
                    # measurement; counted, and the campaign goes on.
                    abandoned[kind] += 1
                    progress(f"{kind} trial {i + 1}: void {MAX_ATTEMPTS} times, abandoned")
                    continue
                r["attempts"] = attempt + 1
                results.append(r)
                if checkpoint is not None:               # a partial file after every trial
                    part = {"partial": True, "which": list(which), "trials": list(results),
                            "watchdog_timeout_ms": 1e3 * WATCHDOG_S,
                            "check_period_ms": 1e3 * CHECK_PERIOD_S}
                    for k in which:
                        part[k] = {"void_attempts": voids[k], "abandoned_trials": abandoned[k],
                                   "void_reasons": dict(void_reasons[k])}
                    checkpoint(summarize(part))
                progress(f"{kind} trial {i + 1}/{trials}: " + ", ".join(
                    f"{k} {v:.2f}" if isinstance(v, float) else f"{k} {v}"
                    for k, v in r.items() if k != "killed"))
            if "monitor" in procs and kind in ("optimizer", "sim"):
                procs.pop("monitor").stop()
    finally:
        for p in procs.values():
            p.stop()
        h.close()
        if keep is None:
            shutil.rmtree(work, ignore_errors=True)
    out: dict[str, Any] = {"command": "python bench/crash_trials.py " + " ".join(sys.argv[1:]),
                           "seed": seed, "watchdog_timeout_ms": 1e3 * WATCHDOG_S,
                           "check_period_ms": 1e3 * CHECK_PERIOD_S,
                           "writer_bound_s": WRITER_BOUND_S,
                           "monitor_rt_priority": rt_priority, "monitor_nice": NICE,
                           "transport": "udp only (SUBNET range, FASTDDS_BUILTIN_TRANSPORTS="
                                        "UDPv4)" if UDP_ONLY else
                                        "rmw_fastrtps LOCALHOST default: shared memory + UDP",
                           "wall_time_s": time.monotonic() - t_start,
                           "load_average_1_5_15": list(os.getloadavg()),
                           "which": list(which)}
    for kind in which:
        out[kind] = {"void_attempts": voids[kind], "abandoned_trials": abandoned[kind],
                     "void_reasons": dict(void_reasons[kind])}
    out["trials"] = results
    return summarize(out)


def summarize(out: dict[str, Any]) -> dict[str, Any]:
    """(Re)compute every trial's verdict and the per-kind summaries of ``out``."""
    global WATCHDOG_S, CHECK_PERIOD_S
    WATCHDOG_S = 1e-3 * out["watchdog_timeout_ms"]
    CHECK_PERIOD_S = 1e-3 * out.get("check_period_ms", 1.0)
    results = out["trials"]
    for r in results:
        r["loss"] = loss_of(r)
    for kind in out.get("which", [k for k in ("optimizer", "sim", "monitor") if k in out]):
        rs = [r for r in results if r["killed"] == kind]
        summary: dict[str, Any] = {"trials": len(rs), "losses": sum(r["loss"] for r in rs),
                                   "void_attempts": out[kind]["void_attempts"],
                                   "abandoned_trials": out[kind].get("abandoned_trials", 0),
                                   "void_reasons": out[kind].get("void_reasons", {})}
        for key in ("last_good_to_zero_ms", "kill_to_zero_ms", "last_good_to_zero_at_actuators_ms",
                    "sim_effort_zero_after_last_good_ms", "sim_effort_zero_after_last_command_ms",
                    "loss_window_ms"):
            vals = [r[key] for r in rs if r.get(key) is not None]
            if vals:
                summary[key] = {"median": percentile(vals, 0.5), "p99": percentile(vals, 0.99),
                                "max": max(vals), "min": min(vals)}
        if kind in ("optimizer", "sim"):
            summary["within_watchdog_plus_period"] = sum(r["within_watchdog_plus_period"]
                                                         for r in rs)
            summary["fault_reasons"] = dict(Counter(r["fault_reason"] for r in rs))
        if kind == "monitor":
            summary["readable_as_is"] = sum(r["readable_as_is"] for r in rs)
            summary["readable_after_recover"] = sum(r["recovered"] for r in rs)
            summary["checked_probes"] = sum(r["checked_probes"] for r in rs)
            summary["checked_messages"] = sum(r["checked_messages"] for r in rs)
            summary["sim_torque_left_on"] = sum(any(r["last_command_seen"] or ())
                                                for r in rs)
            summary["sim_torque_zeroed"] = sum(
                r["sim_effort_zero_after_last_command_ms"] is not None for r in rs)
            summary["sim_command_timeouts_after_kill"] = sum(
                r.get("sim_command_timeouts_after_kill") or 0 for r in rs)
            summary["monitor_cut_before_kill"] = sum(r["monitor_cut_before_kill"] for r in rs)
            summary["problems"] = [p for r in rs for p in r["problems"]]
        out[kind] = summary
    out.pop("trials")
    out["trials"] = results                              # last in the file
    return out


def percentile(values: Sequence[float], q: float) -> float:
    v = sorted(values)
    x = q * (len(v) - 1)
    i = int(x)
    return v[i] if i + 1 >= len(v) else v[i] + (x - i) * (v[i + 1] - v[i])


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["_monitor"]:
        split = argv.index("--ros-args") if "--ros-args" in argv else len(argv)
        own, rest = argv[1:split], argv[split:]
        return _monitor_child(Path(own[own.index("--bag") + 1]), rest)
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=20, help="trials per process killed")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--which", default="optimizer,sim,monitor")
    parser.add_argument("--domain-id", type=int, default=40 + (os.getpid() + 31) % 50)
    parser.add_argument("--out", type=Path,
                        default=ROOT / "results" / "reliability" / "crash_trials.json")
    parser.add_argument("--watchdog-ms", type=float, default=1e3 * WATCHDOG_S,
                        help="the monitor's watchdog_timeout_s, in ms (default 10)")
    parser.add_argument("--rt-priority", type=int, default=0, metavar="P",
                        help="run the monitor under chrt -f P (SCHED_FIFO; 0 = normal)")
    parser.add_argument("--transport", choices=("default", "udp"), default="default",
                        help="Fast DDS transports of every process: its default (shared "
                        "memory + UDP) or udp only (FASTDDS_BUILTIN_TRANSPORTS=UDPv4)")
    parser.add_argument("--nice", type=int, default=0, metavar="N",
                        help="run the monitor under nice -n N (negative: favoured by the "
                        "scheduler without real-time priority; 0 = normal)")
    parser.add_argument("--keep", type=Path, default=None,
                        help="keep the node logs (and failed bags) in this folder")
    parser.add_argument("--resummarize", type=Path, default=None, metavar="FILE",
                        help="recompute the verdicts and summaries of a results file in place")
    args = parser.parse_args(argv)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    if args.resummarize is not None:
        out = summarize(json.loads(args.resummarize.read_text()))
        args.resummarize.write_text(json.dumps(out, indent=2) + "\n")
        print(f"rewrote {args.resummarize}")
        return 1 if any(out[k]["losses"] for k in out["which"]) else 0
    sys.setswitchinterval(0.0002)
    global UDP_ONLY, NICE
    UDP_ONLY, NICE = args.transport == "udp", args.nice
    out = run(trials=args.trials, seed=args.seed, which=args.which.split(","),
              domain_id=args.domain_id, watchdog_s=1e-3 * args.watchdog_ms,
              rt_priority=args.rt_priority, keep=args.keep,
              checkpoint=lambda part: args.out.write_text(json.dumps(part, indent=2) + "\n"))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=2) + "\n")
    for kind in args.which.split(","):
        s = out[kind]
        print(f"{kind}: {s['trials']} trials, {s['losses']} losses; "
              + "; ".join(f"{k} {v}" for k, v in s.items() if k not in ("trials", "losses")))
    print(f"wrote {args.out}")
    return 1 if any(out[k]["losses"] for k in args.which.split(",")) else 0


if __name__ == "__main__":
    raise SystemExit(main())
