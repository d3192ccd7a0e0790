"""LogTimeline and clock segments: log times never go back, a clock reset continues the
timeline, and readers put header stamps back on it (pure: no ROS)."""
from __future__ import annotations

import random

from kick_ros.bag.logtime import LogTimeline, clock_segments, place_stamp

MS = 1_000_000


def test_one_kick_on_sim_time_is_logged_at_sim_time():
    tl = LogTimeline(sim_time=True)
    assert tl.waiting_for_clock
    assert tl.log_time(123, fallback_ns=0) == 0  # before any /clock: the node clock's
    out = []
    for k in range(100):
        tl.clock(k * MS)
        out.append(tl.log_time(10**18 + k))  # reception (system clock) does not matter
    assert out == [k * MS for k in range(100)]
    assert tl.offset_ns == 0 and tl.clock_steps_back == 0 and tl.held_back == 0


def test_a_clock_reset_continues_the_timeline_and_readers_find_the_offset():
    tl = LogTimeline(sim_time=True)
    clocks, states = [], []                  # (log, sim), (log, stamp)
    for kick in range(3):
        for k in range(200):
            sim = k * MS
            # the state of instant k arrives just before the /clock of k
            states.append((tl.log_time(0), sim))
            tl.clock(sim)
            clocks.append((tl.log_time(0), sim))
    logs = [t for t, _ in clocks]
    assert logs == sorted(logs)
    # each kick one clock period after the end of the one before
    assert tl.clock_steps_back == 2 and tl.offset_ns == 2 * 200 * MS
    segments = clock_segments(clocks)
    assert [s.offset_ns for s in segments] == [0, 200 * MS, 2 * 200 * MS]
    assert logs == list(range(0, 600 * MS, MS))
    # every state, stamped in its own kick's sim time, lands within one tick of its log
    # time -- also the first of each kick, logged before its kick's first /clock
    for log, stamp in states:
        assert abs(place_stamp(segments, stamp, log) - log) <= MS
    assert place_stamp([], 5, 10**12) == 5


def test_reception_times_are_kept_and_a_late_one_held_to_the_previous():
    rng = random.Random(4)
    tl = LogTimeline(sim_time=False)
    received = sorted(rng.randrange(10**18, 10**18 + 10**9) for _ in range(500))
    received[200] = received[150]            # taken late: received before its predecessor
    out = [tl.log_time(r) for r in received]
    assert out == sorted(out) and tl.held_back == 1
    assert out[200] == received[199] and out[:200] == received[:200]
