"""The emulated rig's CAN bus between processes (kick_ros/hardware/loopback_bus.py): every
other bus on the channel hears a frame, once, in order; a bus never hears itself; a bus that
opens later is found; a closed one costs nothing; bad channels and CAN FD are refused."""
from __future__ import annotations

import subprocess
import sys

import pytest

can = pytest.importorskip("can")

from kick_ros.hardware.loopback_bus import INTERFACE, LoopbackBus  # noqa: E402


def _frame(i: int, data: bytes = b"\x01\x02\x03", **kw) -> "can.Message":
    return can.Message(arbitration_id=i, data=data, is_extended_id=False, **kw)


def test_every_other_bus_hears_each_frame_once_in_order(tmp_path):
    a, b, c = (LoopbackBus(tmp_path) for _ in range(3))
    try:
        for i in range(200):
            a.send(_frame(i, bytes([i % 256] * (i % 9))))
        for bus in (b, c):
            got = [bus.recv(timeout=1.0) for _ in range(200)]
            assert [m.arbitration_id for m in got] == list(range(200))
            assert [bytes(m.data) for m in got] == [bytes([i % 256] * (i % 9)) for i in range(200)]
            assert bus.recv(timeout=0.05) is None  # once
        assert a.recv(timeout=0.05) is None      # never its own
    finally:
        for bus in (a, b, c):
            bus.shutdown()


def test_flags_and_extended_ids_survive(tmp_path):
    with LoopbackBus(tmp_path) as a, LoopbackBus(tmp_path) as b:
        a.send(can.Message(arbitration_id=0x1ABCDEF0, data=b"", is_extended_id=True))
        a.send(can.Message(arbitration_id=0x7FF, is_remote_frame=True, dlc=4,
                           is_extended_id=False))
        m1, m2 = b.recv(timeout=1.0), b.recv(timeout=1.0)
        assert m1.is_extended_id and m1.arbitration_id == 0x1ABCDEF0 and m1.dlc == 0
        assert m2.is_remote_frame and m2.dlc == 4 and not m2.is_extended_id


def test_a_bus_opened_later_is_found_and_a_closed_one_costs_nothing(tmp_path):
    a = LoopbackBus(tmp_path)
    b = LoopbackBus(tmp_path)  # opened after a: a sends to it from its next frame on
    try:
        a.send(_frame(1))
        assert b.recv(timeout=1.0).arbitration_id == 1
        b.shutdown()
        assert sorted(p.name for p in tmp_path.iterdir()) == [f"{a.port}.port"]
        a.send(_frame(2))  # nobody left: no error
    finally:
        a.shutdown()
    assert list(tmp_path.iterdir()) == []


def test_frames_cross_processes(tmp_path):
    code = ("import sys, can; from kick_ros.hardware.loopback_bus import LoopbackBus\n"
            "b = LoopbackBus(sys.argv[1]); print('ready', flush=True)\n"
            "m = b.recv(timeout=10.0); print(hex(m.arbitration_id), bytes(m.data).hex())\n"
            "b.send(can.Message(arbitration_id=m.arbitration_id + 1, data=m.data,"
            " is_extended_id=False)); b.shutdown()\n")
    proc = subprocess.Popen([sys.executable, "-c", code, str(tmp_path)], stdout=subprocess.PIPE,
                            text=True)
    assert proc.stdout.readline().strip() == "ready"
    with can.Bus(interface=INTERFACE, channel=str(tmp_path)) as a:  # via the entry point
        a.send(_frame(0x10, b"\xaa\xbb"))
        reply = a.recv(timeout=10.0)
    out, _ = proc.communicate(timeout=10)
    assert out.strip() == "0x10 aabb"
    assert reply.arbitration_id == 0x11 and bytes(reply.data) == b"\xaa\xbb"


def test_bad_channel_and_fd_frames_are_refused(tmp_path):
    with pytest.raises(can.CanInitializationError, match="channel must be a directory"):
        LoopbackBus("")
    (tmp_path / "file").write_text("x")
    with pytest.raises(can.CanInitializationError, match="cannot create channel directory"):
        LoopbackBus(tmp_path / "file" / "sub")
    with pytest.raises(can.CanInitializationError, match="receive_own_messages"):
        LoopbackBus(tmp_path, receive_own_messages=True)
    with LoopbackBus(tmp_path) as a:
        with pytest.raises(can.CanOperationError, match="classic CAN frames only"):
            a.send(can.Message(arbitration_id=1, data=bytes(12), is_fd=True))
