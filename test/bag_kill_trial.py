"""Kill a recording with SIGKILL and check what survives (test_bag_crash.py, and the figures).

A child process records three contract topics at a fixed rate with :class:`BagWriter`
(messages serialised by rclpy, stamped with the steady clock, MCAP ``sequence`` = tick)
and prints ``D <durable_count>`` whenever a flush has handed messages to the OS. The
parent kills it with SIGKILL at a random moment after a few flushes and then checks:

* the bag opens as it is (rosbags ``AnyReader`` on the folder and the ``mcap`` reader),
  its log times never go back and ``metadata.yaml`` counts no more than the file holds
  (:func:`read_as_is`, also used by ``bench/bag_crash_trials.py`` on the nodes' bags);
* it holds exactly the first N messages written, in order, each decoding to exactly
  the message written, with N >= the last durable count the child reported (nothing flushed is lost,
  nothing is corrupted);
* after ``recover_bag`` the same N messages are there and ``metadata.yaml`` counts match.

It measures the loss as the steady-clock time from the newest recorded message to the
kill. Run ``.venv/bin/python test/bag_kill_trial.py --trials 20`` for the figures.
"""
from __future__ import annotations

import argparse
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import List, Tuple

__all__ = ["TrialResult", "run_trial", "TOPICS", "make_message", "make_payload", "main",
           "AsIsRead", "read_as_is"]

TOPICS: Tuple[Tuple[str, str], ...] = (
    ("/clock", "rosgraph_msgs/msg/Clock"),
    ("/joint_states", "sensor_msgs/msg/JointState"),
    ("/kick/torque_request", "std_msgs/msg/Float64MultiArray"),
)


def make_message(topic_index: int, tick: int, stamp_ns: int) -> object:
    """The rclpy message the child writes for ``(topic, tick)`` at ``stamp_ns``."""
    sec, nsec = divmod(stamp_ns, 1_000_000_000)
    sec %= 2**31
    if topic_index == 0:
        from rosgraph_msgs.msg import Clock
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = sec, nsec
    elif topic_index == 1:
        from sensor_msgs.msg import JointState
        msg = JointState(name=["ankle", "knee", "hip", "rail"],
                         position=[tick * 1e-3, -tick * 1e-3, 0.5, 0.9],
                         velocity=[float(tick), 0.0, 0.0, 0.0], effort=[1.0, 2.0, 3.0, 0.0])
        msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nsec
        msg.header.frame_id = "wall"
    else:
        from std_msgs.msg import Float64MultiArray
        msg = Float64MultiArray(data=[float(tick), 0.25 * tick, -1.5])
    return msg


def make_payload(topic_index: int, tick: int, stamp_ns: int) -> bytes:
    """CDR bytes of :func:`make_message` (rclpy; padding bytes are not deterministic)."""
    from rclpy.serialization import serialize_message
    return bytes(serialize_message(make_message(topic_index, tick, stamp_ns)))


def _child(bag: Path, rate_hz: float, flush_period_s: float) -> None:
    from kick_ros.bag.offered_qos import QosProfile
    from kick_ros.bag.writer import BagWriter
    period_ns = int(1e9 / rate_hz)
    writer = BagWriter(bag, flush_period_s=flush_period_s)
    writer.open()
    for topic, msgtype in TOPICS:
        writer.add_topic(topic, msgtype, offered_qos=[QosProfile()])
    reported = 0
    tick = 0
    next_t = time.monotonic_ns()
    out = sys.stdout
    while True:
        stamp = time.monotonic_ns()
        for k, (topic, _) in enumerate(TOPICS):
            writer.write(topic, make_payload(k, tick, stamp), log_time_ns=stamp, sequence=tick)
        durable = writer.durable_message_count
        if durable != reported:
            out.write(f"D {durable}\n")
            out.flush()
            reported = durable
        tick += 1
        next_t += period_ns
        delay = next_t - time.monotonic_ns()
        if delay > 0:
            time.sleep(delay / 1e9)


@dataclass
class TrialResult:
    """Outcome of one SIGKILL trial (times in s).

    Attributes:
        reported_durable: last durable message count the child printed before dying.
        recorded: messages in the bag as found after the kill (= after recovery).
        readable_as_is: rosbags and the mcap reader opened the bag without recovery.
        cut_mid_write: the file does not end with the MCAP magic, i.e. the kill landed
            inside a flush's ``pwrite`` (then only recovery can make it readable).
        intact: the recorded messages are exactly the first ``recorded`` ones written.
        recovered_consistent: after recovery the content is unchanged and
            metadata.yaml counts match the file.
        loss_s: steady-clock time from the newest recorded message to the kill.
        problems: descriptions of failed checks (empty when all passed).
    """

    reported_durable: int
    recorded: int
    readable_as_is: bool
    cut_mid_write: bool
    intact: bool
    recovered_consistent: bool
    loss_s: float
    problems: List[str]

    @property
    def ok(self) -> bool:
        """All checks passed."""
        return not self.problems


def _read_mcap(path: Path) -> List[Tuple[str, int, int, bytes]]:
    from mcap.reader import make_reader
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        return [(ch.topic, msg.sequence, msg.log_time, bytes(msg.data))
                for _, ch, msg in reader.iter_messages(log_time_order=False)]


def _read_rosbags(folder: Path) -> List[Tuple[str, int, bytes]]:
    from rosbags.highlevel import AnyReader
    with AnyReader([folder]) as reader:
        return [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]


@dataclass
class AsIsRead:
    """A bag read as a crash left it, before any recovery.

    Attributes:
        messages: ``(topic, log_time_ns, cdr)`` in file order (the mcap reader's).
        opens: rosbags (the folder, with only the bag's own type definitions) and the mcap
            reader both read every message, and agree.
        in_log_order: the log times never go back in the file.
        yaml_consistent: ``metadata.yaml`` lists every topic of the file with its type and
            counts no more messages, per topic and in all, than the file holds.
        summary: the file ends with a summary (the writer closed it).
        problems: one line per failed check.
    """

    messages: List[Tuple[str, int, bytes]]
    opens: bool
    in_log_order: bool
    yaml_consistent: bool
    summary: bool
    problems: List[str]


def read_as_is(bag: Path) -> AsIsRead:
    """Read the bag folder ``bag`` as it is with rosbags and the mcap reader and check it
    (:class:`AsIsRead`); nothing is written."""
    from mcap.reader import make_reader

    from kick_ros.bag.metadata import read_metadata_yaml

    problems: List[str] = []
    mcap_path = next(bag.glob("*.mcap"))
    direct: List[Tuple[str, int, bytes]] = []
    types: dict = {}
    summary = False
    try:
        with open(mcap_path, "rb") as fh:
            reader = make_reader(fh)
            summary = reader.get_summary() is not None
            for schema, ch, msg in reader.iter_messages(log_time_order=False):
                direct.append((ch.topic, msg.log_time, bytes(msg.data)))
                types[ch.topic] = schema.name if schema else ""
        via = [(t, stamp, data) for t, stamp, data in _read_rosbags(bag)]
        opens = via == direct
        if not opens:
            problems.append(f"rosbags ({len(via)} messages) and the mcap reader "
                            f"({len(direct)}) disagree")
    except Exception as exc:  # noqa: BLE001 - any reader failure is the finding
        opens = False
        problems.append(f"does not open as it is: {type(exc).__name__}: "
                        f"{str(exc).splitlines()[0] if str(exc) else ''}")
    back = sum(1 for a, b in zip(direct, direct[1:]) if b[1] < a[1])
    if back:
        problems.append(f"log time goes back {back} times in the file")
    held: dict = {}
    for topic, _, _ in direct:
        held[topic] = held.get(topic, 0) + 1
    try:
        meta = read_metadata_yaml(bag)
        listed = {t.name: t for t in meta.topics}
        bad = [f"{t} ({n} in the file) not listed" for t, n in held.items() if t not in listed]
        bad += [f"{t.name} counts {t.message_count} > {held.get(t.name, 0)} in the file"
                for t in meta.topics if t.message_count > held.get(t.name, 0)]
        bad += [f"{t} is {types[t]} in the file, {listed[t].type} in the yaml"
                for t in held if t in listed and types.get(t) and types[t] != listed[t].type]
        if meta.message_count != sum(t.message_count for t in meta.topics) \
                or meta.message_count > len(direct):
            bad.append(f"message_count {meta.message_count} (file {len(direct)})")
    except Exception as exc:  # noqa: BLE001
        bad = [f"unreadable: {exc}"]
    if bad:
        problems.append("metadata.yaml: " + "; ".join(bad))
    return AsIsRead(messages=direct, opens=opens, in_log_order=not back,
                    yaml_consistent=not bad, summary=summary, problems=problems)


def _check_content(msgs: List[Tuple[str, int, int, bytes]]) -> List[str]:
    """Each message must decode (rclpy) to exactly what the child wrote.

    Bytes are not compared: rclpy's CDR leaves alignment padding uninitialised.
    """
    from rclpy.serialization import deserialize_message
    problems = []
    names = [t for t, _ in TOPICS]
    for k, (topic, seq, stamp, data) in enumerate(msgs):
        tick, ti = divmod(k, len(TOPICS))
        if topic != names[ti] or seq != tick:
            problems.append(f"message {k}: expected {names[ti]} tick {tick}, got {topic} {seq}")
            break
        expected = make_message(ti, tick, stamp)
        try:
            got = deserialize_message(data, type(expected))
        except Exception as exc:
            problems.append(f"message {k} ({topic} tick {tick}): does not decode ({exc})")
            break
        if got != expected:
            problems.append(f"message {k} ({topic} tick {tick}): content differs from written")
            break
    return problems


def run_trial(*, workdir: Path, seed: int, rate_hz: float = 1000.0,
              flush_period_s: float = 0.2, min_flushes: int = 3) -> TrialResult:
    """Record in a child, SIGKILL it at a random moment, and check the bag."""
    from kick_ros.bag.mcapfile import MAGIC
    from kick_ros.bag.metadata import read_metadata_yaml
    from kick_ros.bag.recover import recover_bag

    rng = random.Random(seed)
    bag = workdir / f"trial_{seed}"
    if bag.exists():
        shutil.rmtree(bag)
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    child = subprocess.Popen(
        [sys.executable, str(Path(__file__).resolve()), "_child", "--bag", str(bag),
         "--rate", str(rate_hz), "--flush-period", str(flush_period_s)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    durable = 0
    flushes = 0
    assert child.stdout is not None
    try:
        while flushes < min_flushes:
            line = child.stdout.readline()
            if not line:
                err = child.stderr.read() if child.stderr else ""
                raise RuntimeError(f"crash trial child exited early: {err.strip()[-300:]}")
            if line.startswith("D "):
                durable = int(line.split()[1])
                flushes += 1
        time.sleep(rng.uniform(0.0, 2.0 * flush_period_s))
        t_kill = time.monotonic_ns()
        os.kill(child.pid, signal.SIGKILL)
    finally:
        if child.poll() is None:
            child.kill()
        rest, _ = child.communicate()
    for line in rest.splitlines():
        if line.startswith("D "):
            durable = int(line.split()[1])
    problems: List[str] = []
    mcap_path = bag / f"{bag.name}_0.mcap"
    with open(mcap_path, "rb") as fh:
        fh.seek(-len(MAGIC), 2)
        cut_mid_write = fh.read() != MAGIC
    as_is = read_as_is(bag)
    readable = as_is.opens
    direct = _read_mcap(mcap_path) if readable else []
    if not cut_mid_write:  # a cut file (kill inside pwrite): recovery must fix it
        problems += as_is.problems
    report = recover_bag(bag)
    after = _read_mcap(mcap_path)
    if readable and after != direct:
        problems.append("recovery changed the messages")
    problems += _check_content(after)
    if len(after) < durable:
        problems.append(f"lost flushed messages: {len(after)} recorded < {durable} reported")
    meta = read_metadata_yaml(bag)
    counts = {t.name: t.message_count for t in meta.topics}
    actual: dict = {}
    for topic, *_ in after:
        actual[topic] = actual.get(topic, 0) + 1
    consistent = counts == {t: actual.get(t, 0) for t, _ in TOPICS} and \
        meta.message_count == len(after) == report.message_count
    if not consistent:
        problems.append(f"metadata.yaml counts {counts} != file {actual}")
    newest = max((s for _, _, s, _ in after), default=0)
    return TrialResult(reported_durable=durable, recorded=len(after), readable_as_is=readable,
                       cut_mid_write=cut_mid_write,
                       intact=not any("message " in p for p in problems),
                       recovered_consistent=consistent, loss_s=(t_kill - newest) / 1e9,
                       problems=problems)


def main(argv: List[str] | None = None) -> int:
    """CLI: ``--trials N`` SIGKILL trials; prints one line per trial and a summary."""
    parser = argparse.ArgumentParser(prog="test/bag_kill_trial.py")
    parser.add_argument("mode", nargs="?", default="trials", choices=["trials", "_child"])
    parser.add_argument("--bag", type=Path)
    parser.add_argument("--trials", type=int, default=10)
    parser.add_argument("--rate", type=float, default=1000.0, help="ticks per s (3 msgs each)")
    parser.add_argument("--flush-period", type=float, default=0.2, help="s")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if args.mode == "_child":
        _child(args.bag, args.rate, args.flush_period)
        return 0
    work = Path(tempfile.mkdtemp(prefix="kick_crash_"))
    results = []
    try:
        for i in range(args.trials):
            r = run_trial(workdir=work, seed=args.seed + i, rate_hz=args.rate,
                          flush_period_s=args.flush_period)
            results.append(r)
            print(f"trial {i}: recorded {r.recorded} (durable reported {r.reported_durable}), "
                  f"readable as is: {r.readable_as_is}"
                  f"{' (killed inside a write)' if r.cut_mid_write else ''}, "
                  f"loss {r.loss_s * 1e3:.1f} ms, "
                  f"{'ok' if r.ok else 'FAIL: ' + '; '.join(r.problems)}")
            shutil.rmtree(work / f"trial_{args.seed + i}", ignore_errors=True)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    losses = [r.loss_s * 1e3 for r in results]
    failed = sum(not r.ok for r in results)
    print(f"{len(results)} trials, flush period {args.flush_period} s, rate {args.rate} Hz x "
          f"{len(TOPICS)} topics: loss max {max(losses):.1f} ms, mean "
          f"{sum(losses) / len(losses):.1f} ms; readable without recovery "
          f"{sum(r.readable_as_is for r in results)}/{len(results)}; failed checks {failed}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
