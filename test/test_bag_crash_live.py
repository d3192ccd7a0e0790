"""A few SIGKILLs of the real ``kick run`` and of the ``recorder`` process beside the
monitor (bench/bag_crash_trials.py, whose 20-trial run gives the README's figures): each
bag opens as it is in rosbags and mcap, in log-time order, with a consistent
metadata.yaml, and holds every message an independent subscriber saw more than the loss
bound before the kill."""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

pytest.importorskip("rclpy")
pytest.importorskip("rosbags")

ROOT = Path(__file__).resolve().parents[1]
from conftest import domain_id  # noqa: E402
DOMAIN_ID = domain_id("bag_crash_live")


@pytest.fixture()
def trials(monkeypatch):
    monkeypatch.setenv("ROS_DOMAIN_ID", str(DOMAIN_ID))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.syspath_prepend(str(ROOT / "bench"))
    import bag_crash_trials
    yield bag_crash_trials
    sys.modules.pop("bag_crash_trials", None)


def test_killed_bags_open_as_they_are_and_keep_what_is_older_than_the_bound(trials, tmp_path):
    out = trials.run(trials=2, seed=3, which=["kick_run", "recorder"], domain_id=DOMAIN_ID,
                     keep=tmp_path, kick_s=1.0, progress=lambda line: None)
    for kind in ("kick_run", "recorder"):
        s = out[kind]
        assert s["trials"] == 2
        assert s["opened_as_is"] == s["in_log_order"] == s["yaml_consistent"] == 2, s
        assert s["losses"] == 0, (kind, s["problems"], [
            {k: v for k, v in r.items() if k not in ("recover_changes", "in_bag_not_seen_by_watcher")}
            for r in out["trials"] if r["kind"] == kind])
    # the comparison had something to compare, and recovery only completed the summaries
    # (and metadata.yaml's counts, which may lag the file by the last flush: consistent
    # means it counts no more than the file holds)
    assert out["recorder"]["checked_probes"] > 0 and out["recorder"]["checked_messages"] > 0
    assert out["kick_run"]["checked_messages"] > 0
    for r in out["trials"]:
        assert r["recover_status"] == "complete" or all(
            c.split(":")[0] in ("summary", "cut", "salvaged", "message indexes",
                                "metadata.yaml") for c in r["recover_changes"]), \
            r["recover_changes"]
