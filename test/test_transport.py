"""The executables ask Fast DDS for UDP only (kick_ros.nodes.transport), and it takes.

The choice itself is a plain function of the environment; whether Fast DDS honours it is
checked on the real ``monitor`` executable: a participant with the shared-memory
transport maps ``/dev/shm/fastrtps_port*`` segments, one on UDP alone maps none. Waits
are hang guards, not timing claims.
"""
from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from kick_ros.nodes.transport import UDP_ONLY, prefer_udp

BIN = Path(sys.executable).parent
from conftest import domain_id  # noqa: E402
DOMAIN_ID = domain_id("transport")


def test_udp_only_unless_the_user_chose():
    env: dict[str, str] = {}
    assert prefer_udp(env) is None and env["FASTDDS_BUILTIN_TRANSPORTS"] == UDP_ONLY
    for chosen in ({"FASTDDS_BUILTIN_TRANSPORTS": "DEFAULT"},
                   {"FASTRTPS_DEFAULT_PROFILES_FILE": "/etc/fastdds.xml"},
                   {"FASTDDS_DEFAULT_PROFILES_FILE": "/etc/fastdds.xml"},
                   {"RMW_FASTRTPS_USE_QOS_FROM_XML": "1"},
                   {"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"}):
        env = dict(chosen)
        assert prefer_udp(env) is None and env == chosen, chosen
    env = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    warning = prefer_udp(env)
    assert warning is not None and "shared memory" in warning and "\n" not in warning
    assert env["FASTDDS_BUILTIN_TRANSPORTS"] == UDP_ONLY  # asked for; rmw overrides it


def _shm_ports_of_a_running_monitor(range_: str, log: Path) -> tuple[int, str]:
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("FASTDDS_", "FASTRTPS_", "RMW_FASTRTPS_"))}
    env.update(ROS_DOMAIN_ID=str(DOMAIN_ID), ROS_AUTOMATIC_DISCOVERY_RANGE=range_,
               PYTHONUNBUFFERED="1")
    with open(log, "w") as out:
        proc = subprocess.Popen([str(BIN / "monitor")], stdout=out, stderr=subprocess.STDOUT,
                                env=env)
    try:
        deadline = time.monotonic() + 60.0
        while "active: DISARMED" not in log.read_text():
            assert proc.poll() is None, log.read_text()
            assert time.monotonic() < deadline, "the monitor did not come up"
            time.sleep(0.05)
        maps = Path(f"/proc/{proc.pid}/maps").read_text()
        return sum("/dev/shm/fastrtps_port" in line for line in maps.splitlines()), \
            log.read_text()
    finally:
        proc.send_signal(2)
        proc.wait(timeout=20)


@pytest.mark.skipif(not Path("/proc/self/maps").exists(), reason="needs /proc")
def test_the_monitor_runs_on_udp_alone_at_the_subnet_range(tmp_path):
    ports, text = _shm_ports_of_a_running_monitor("SUBNET", tmp_path / "subnet.log")
    assert ports == 0 and "shared memory" not in text
    ports, text = _shm_ports_of_a_running_monitor("LOCALHOST", tmp_path / "localhost.log")
    assert ports > 0                                       # rmw_fastrtps installs it there
    assert sum("shared memory" in line for line in text.splitlines()) == 1  # and it says so
