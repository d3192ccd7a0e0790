"""What a killed recording's bag holds against what an independent watcher saw
(bench/crash_trials.py, bench/bag_crash_trials.py): read by rosbags and by the mcap reader
(:func:`read_bag_both`), messages compared decoded (:func:`compare_bag`; the CDR bytes of
one message differ by path and carry uninitialised padding), the watcher's probe messages
(:func:`probe_seqs`). A library, not a benchmark.
"""
from __future__ import annotations

import math
import re
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

from crash_harness import WRITER_BOUND_S, Harness  # bench/


def read_bag_both(bag: Path) -> list[tuple[str, bytes]]:
    """Messages via the mcap reader and via rosbags; ValueError if they disagree."""
    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader

    mcap_path = next(bag.glob("*.mcap"))
    with open(mcap_path, "rb") as fh:
        direct = [(ch.topic, bytes(m.data)) for _, ch, m in
                  make_reader(fh).iter_messages(log_time_order=False)]
    with AnyReader([bag]) as reader:
        via = [(c.topic, bytes(raw)) for c, _, raw in reader.messages()]
    if Counter(direct) != Counter(via):
        raise ValueError("rosbags and the mcap reader disagree")
    return direct


_STATUS_NAME = re.compile(r"DiagnosticStatus\(level=b'[^']*', name='([^']*)'")


def _describe(topic: str, canonical: bytes) -> str:
    """``topic``, and for /diagnostics the status names (who sent it), from the
    :func:`_canonical` form."""
    if topic != "/diagnostics":
        return topic
    names = _STATUS_NAME.findall(canonical.decode(errors="replace"))
    return f"{topic} {'+'.join(names)}"


def probe_seqs(msgs: Sequence[tuple[str, bytes]]) -> list[int]:
    """Sequence numbers of the watcher's probe messages among ``msgs``."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.serialization import deserialize_message

    out = []
    for topic, data in msgs:
        if topic == "/diagnostics" and b"crash_watcher/probe" in data:
            for st in deserialize_message(data, DiagnosticArray).status:
                if st.name == "crash_watcher/probe":
                    out.append(int(st.message))
    return out


def _from_matched_publisher(topic: str, data: bytes | None) -> bool:
    """A message of the simulator or the monitor (not of a freshly started optimiser)."""
    if topic in ("/kick/plan", "/kick/torque_request"):
        return False
    if topic == "/diagnostics":
        return data is not None and (b"kick_ros/monitor" in data or b"kick_ros/sim_node" in data)
    return True


def _canonical(topic: str, data: bytes) -> bytes | None:
    """``data`` decoded as the contract type of ``topic``, as the bytes of its ``repr``
    (None if it does not decode). Not the CDR bytes, even re-serialised: they differ by
    path and carry uninitialised alignment padding (module docstring)."""
    from rclpy.serialization import deserialize_message

    from kick_ros.nodes.bag_recorder import CONTRACT_TOPICS

    cls = next(t.msg_class for t in CONTRACT_TOPICS if t.name == topic)
    try:
        return repr(deserialize_message(data, cls)).encode()
    except Exception:                                    # noqa: BLE001 - any decoder failure
        return None


@dataclass
class BagComparison:
    """What :func:`compare_bag` found (times on this process's steady clock, s).

    Attributes:
        problems: one line per kind of loss (empty: nothing lost or altered).
        checked_probes: probes published in the window and older than the bound.
        checked_messages: contract messages seen here in the window, older than the bound.
        newest_ok: publish time of the newest probe found in the bag.
        unseen: messages in the bag this watcher never saw (decoded).
        missing: ``(t, topic, canonical)`` of the messages missing from the bag.
        late_matched: messages seen here in the window before the bag's first message of
            their publisher (the recorder had not matched it yet): not compared.
    """

    problems: list
    checked_probes: int
    checked_messages: int
    newest_ok: float
    unseen: int
    missing: list
    late_matched: int = 0


def _publisher(topic: str, canonical: bytes | None) -> tuple[str, bytes | None]:
    """Which publisher a message (its :func:`_canonical` form) is of, as far as the window
    needs: ``/diagnostics`` by the node whose status it carries, other topics by topic."""
    if topic == "/diagnostics" and canonical is not None:
        for name in (b"kick_ros/monitor", b"kick_ros/sim_node"):
            if name in canonical:
                return topic, name
    return topic, None


def is_probe(topic: str, canonical: bytes | None) -> bool:
    """Whether a message (its :func:`_canonical` form) is one of the watcher's probes."""
    return topic == "/diagnostics" and canonical is not None and \
        b"crash_watcher/probe" in canonical


def compare_bag(h: Harness, msgs: Sequence[tuple[str, bytes]], *, t_up: float, t_kill: float,
                t_start: float, bound_s: float | None = None,
                matched: Callable[[str, bytes | None], bool] | None = None,
                probes_up: float | None = None) -> BagComparison:
    """The bag's messages ``msgs`` against what this watcher saw: every probe sent between
    ``probes_up`` (default ``t_up``) and ``bound_s`` (default :data:`WRITER_BOUND_S`)
    before ``t_kill``, and every contract message (of a publisher for which ``matched``
    holds; default :func:`_from_matched_publisher`) seen between ``t_up`` and the bound,
    must be in it, decoded by value."""
    bound = WRITER_BOUND_S if bound_s is None else bound_s
    probes_up = t_up if probes_up is None else probes_up
    matched = _from_matched_publisher if matched is None else matched
    problems: list[str] = []
    canon: dict[tuple[str, bytes], bytes | None] = {}

    def c(topic: str, data: bytes) -> tuple[str, bytes | None]:
        key = (topic, data)
        if key not in canon:
            canon[key] = _canonical(topic, data)
        return topic, canon[key]

    undecodable = [topic for topic, data in msgs if c(topic, data)[1] is None]
    in_bag = Counter(c(topic, data) for topic, data in msgs)
    # 1. The probe (unique messages from a publisher matched long before): every one
    # published more than the bound before the kill must be in the bag.
    with h.lock:
        probes = list(h.probes)
    in_bag_seqs = Counter(probe_seqs(msgs))
    checked = [(t, q) for t, q in probes if probes_up <= t < t_kill - bound]
    missing_probes = [t for t, q in checked if in_bag_seqs[q] == 0]
    newest_ok = max((t for t, q in probes if in_bag_seqs[q] > 0), default=probes_up)
    if missing_probes:
        problems.append(f"{len(missing_probes)} of {len(checked)} probe messages older than "
                        f"{bound:g} s missing (oldest {t_kill - min(missing_probes):.3f}"
                        " s before the kill)")
    sent = {q for _, q in probes}
    fake = [q for q in in_bag_seqs if q not in sent or in_bag_seqs[q] > 1]
    if fake:
        problems.append(f"{len(fake)} probe messages in the bag not sent (or twice)")
    # 2. The contract's messages seen here more than the bound before the kill, from
    # publishers matched before the window (the simulator's, the monitor's own): each in
    # the bag at least as many times as seen. (The optimiser's are left out: a new
    # participant is discovered by the monitor up to ~1 s after this watcher, measured.)
    seen = [(t, *c(topic, data)) for t, topic, data in h.since("raw", t_up)]
    # A publisher counts from the bag's first message of it: a new recorder process on a
    # loaded machine matched the monitor's /diagnostics writer seconds after the
    # simulator's (its first 10 messages, never received, were once counted as lost). A
    # crash loses the newest messages, never a publisher's oldest while its later ones stay.
    first_in_bag: dict[tuple[str, bytes | None], float] = {}
    for t, topic, data in seen:
        if in_bag[(topic, data)] > 0:
            key = _publisher(topic, data)
            first_in_bag[key] = min(t, first_in_bag.get(key, t))
    window = [(t, topic, data) for t, topic, data in seen if t < t_kill - bound
              and matched(topic, data)]
    old = [(t, topic, data) for t, topic, data in window
           if t >= first_in_bag.get(_publisher(topic, data), -math.inf)]
    short = Counter((topic, data) for _, topic, data in old) - in_bag
    missing = [(t, topic, data) for t, topic, data in old if short[(topic, data)] > 0]
    if short:
        problems.append(f"{sum(short.values())} of {len(old)} contract messages older than "
                        f"{bound:g} s missing "
                        f"({dict(Counter(_describe(tp, d) for tp, d in short.elements()))})")
    if undecodable:
        problems.append(f"{len(undecodable)} messages in the bag that do not decode "
                        f"({dict(Counter(undecodable))})")
    # 3. Nothing in the bag that was not published (compared decoded; the watcher misses
    # what the new monitor sent before their match: its activation zeros, diagnostics).
    published = Counter(c(topic, data) for _, topic, data in h.since("raw", t_start - 1.0))
    unseen = sum((in_bag - published).values())
    return BagComparison(problems=problems, checked_probes=len(checked),
                         checked_messages=len(old), newest_ok=newest_ok, unseen=unseen,
                         missing=missing, late_matched=len(window) - len(old))
