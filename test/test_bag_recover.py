"""Recovery of cut and damaged bags, ``kick bag info/recover``, and one-line errors."""
from __future__ import annotations

import os
import random
import shutil
from pathlib import Path

import pytest
import yaml

pytest.importorskip("rclpy")
pytest.importorskip("rosbags")
pytest.importorskip("mcap")

from rclpy.serialization import serialize_message  # noqa: E402

from kick_ros.bag import (  # noqa: E402
    BagFormatError,
    BagNotFoundError,
    BagWriteError,
    BagWriter,
    bag_info,
    count_messages,
    format_info,
    read_bag,
    recover_bag,
)


def _messages(n_chunks_hint: int = 0):
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    rng = random.Random(11)
    out = []
    for i in range(400):
        if i % 2:
            m = JointState(name=["ankle", "knee", "hip", "rail"],
                           position=[rng.uniform(-1, 1) for _ in range(4)])
            m.header.stamp.nanosec = i
            out.append(("/joint_states", "sensor_msgs/msg/JointState", m))
        else:
            out.append(("/effort_controller/commands", "std_msgs/msg/Float64MultiArray",
                        Float64MultiArray(data=[float(i), rng.random(), -1.0])))
    return out


@pytest.fixture(scope="module")
def closed_bag(tmp_path_factory):
    """A cleanly closed bag with many small chunks; returns (folder, [(topic, t, raw)])."""
    folder = tmp_path_factory.mktemp("src") / "kick"
    written = []
    now = [0]
    with BagWriter(folder, chunk_size_bytes=2048, background_flush=False,
                   clock_ns=lambda: now[0]) as w:
        w.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        w.add_topic("/effort_controller/commands", "std_msgs/msg/Float64MultiArray")
        for i, (topic, _, msg) in enumerate(_messages()):
            raw = bytes(serialize_message(msg))
            w.write(topic, raw, log_time_ns=1_000_000 * i)
            written.append((topic, 1_000_000 * i, raw))
    return folder, written


def _copy(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    old = dst / f"{src.name}_0.mcap"
    old.rename(dst / f"{dst.name}_0.mcap")
    meta = dst / "metadata.yaml"
    meta.write_text(meta.read_text().replace(f"{src.name}_0.mcap", f"{dst.name}_0.mcap"))
    return dst / f"{dst.name}_0.mcap"


def _chunk_ends(mcap_path: Path) -> list[tuple[int, int]]:
    """(end offset of chunk + its message indexes, messages up to and with it)."""
    from mcap.reader import make_reader
    with open(mcap_path, "rb") as fh:
        summary = make_reader(fh).get_summary()
    total, out = 0, []
    counts = {}
    with open(mcap_path, "rb") as fh:
        reader = make_reader(fh)
        for _, _, msg in reader.iter_messages(log_time_order=False):
            counts[msg.log_time] = 1
    for ci in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
        n = sum(1 for t in counts if ci.message_start_time <= t <= ci.message_end_time)
        total += n
        out.append((ci.chunk_start_offset + ci.chunk_length + ci.message_index_length, total))
    return out


def _read_all(folder: Path) -> list[tuple[str, int, bytes]]:
    from rosbags.highlevel import AnyReader
    with AnyReader([folder]) as reader:
        return [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]


def _check_recovered(folder: Path, written, at_least: int) -> int:
    from mcap.reader import make_reader
    got = _read_all(folder)
    assert got == written[:len(got)], "recovered messages are not a prefix of those written"
    assert len(got) >= at_least
    doc = yaml.safe_load((folder / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert doc["message_count"] == len(got)
    per = {}
    for topic, _, _ in got:
        per[topic] = per.get(topic, 0) + 1
    listed = {t["topic_metadata"]["name"]: t["message_count"]
              for t in doc["topics_with_message_count"]}
    assert set(per) <= set(listed)
    assert listed == {t: per.get(t, 0) for t in listed}
    if got:
        assert doc["starting_time"]["nanoseconds_since_epoch"] == got[0][1]
        assert doc["duration"]["nanoseconds"] == got[-1][1] - got[0][1]
    with open(folder / f"{folder.name}_0.mcap", "rb") as fh:
        summary = make_reader(fh).get_summary()
        assert summary is not None and summary.statistics.message_count == len(got)
    assert bag_info(folder).complete and not bag_info(folder).notes
    return len(got)


def test_recover_truncated_anywhere(closed_bag, tmp_path):
    src, written = closed_bag
    size = (src / f"{src.name}_0.mcap").stat().st_size
    ends = _chunk_ends(src / f"{src.name}_0.mcap")
    rng = random.Random(5)
    cuts = sorted({rng.randrange(200, size) for _ in range(25)} |
                  {ends[0][0], ends[0][0] + 5, ends[3][0] - 3, size - 1, size - 40})
    salvaged_any = False
    for k, cut in enumerate(cuts):
        mcap_path = _copy(src, tmp_path / f"cut{k}")
        with open(mcap_path, "r+b") as fh:
            fh.truncate(cut)
        complete_before = max([n for end, n in ends if end <= cut], default=0)
        report = recover_bag(mcap_path.parent)
        assert report.status == "recovered"
        n = _check_recovered(mcap_path.parent, written, complete_before)
        salvaged_any |= report.salvaged > 0
        assert n == report.message_count
        again = recover_bag(mcap_path.parent)  # idempotent
        assert again.status == "complete" and again.message_count == n
    assert salvaged_any, "no cut fell inside a chunk whose messages could be salvaged"


def test_recover_crash_layout_and_garbage(closed_bag, tmp_path):
    """A file left by a killed writer (open tail), then the same with trailing garbage."""
    from std_msgs.msg import Float64MultiArray
    folder = tmp_path / "killed"
    now = [0]
    w = BagWriter(folder, background_flush=False, clock_ns=lambda: now[0])
    w.open()
    w.add_topic("/c", "std_msgs/msg/Float64MultiArray")
    written = []
    for i in range(32):
        raw = bytes(serialize_message(Float64MultiArray(data=[float(i)])))
        w.write("/c", raw, log_time_ns=i)
        written.append(("/c", i, raw))
        now[0] += 50_000_000
    durable = w.durable_message_count
    assert 0 < durable < 32
    snap = tmp_path / "snap"
    mcap_path = _copy(folder, snap)
    w.close()
    info = bag_info(snap)
    assert not info.complete and info.message_count == durable
    assert any("no summary" in n for n in info.notes)
    report = recover_bag(snap)
    assert report.bytes_dropped == 0 and report.message_count == durable
    _check_recovered(snap, written, durable)
    with open(mcap_path, "ab") as fh:
        fh.write(b"\0" * 100)
    report = recover_bag(snap)
    assert report.status == "recovered" and report.message_count == durable
    _check_recovered(snap, written, durable)


def test_recover_corrupt_chunk_keeps_prefix(closed_bag, tmp_path):
    src, written = closed_bag
    mcap_path = _copy(src, tmp_path / "corrupt")
    ends = _chunk_ends(mcap_path)
    with open(mcap_path, "r+b") as fh:
        fh.seek(ends[2][0] + 100)  # inside the 4th chunk's records
        byte = fh.read(1)
        fh.seek(ends[2][0] + 100)
        fh.write(bytes([byte[0] ^ 0xFF]))
    report = recover_bag(mcap_path.parent)
    assert "CRC" in report.problem
    assert _check_recovered(mcap_path.parent, written, ends[2][1]) == ends[2][1]


def test_recover_refuses_bag_being_written(tmp_path):
    with BagWriter(tmp_path / "busy") as w:
        w.add_topic("/c", "std_msgs/msg/Float64MultiArray")
        with pytest.raises(BagWriteError, match="still being written"):
            recover_bag(tmp_path / "busy")


def test_errors_are_one_line(tmp_path):
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "empty_0.mcap").write_bytes(b"")
    (tmp_path / "text").mkdir()
    (tmp_path / "text" / "text_0.mcap").write_text("rosbag2_bagfile_information: {}\n")
    (tmp_path / "nomcap").mkdir()
    (tmp_path / "nomcap" / "metadata.yaml").write_text("x: 1\n")
    (tmp_path / "plain.txt").write_text("hello")
    (tmp_path / "hdr").mkdir()
    (tmp_path / "hdr" / "hdr_0.mcap").write_bytes(b"\x89MCAP0\r\n\x01\x05")
    cases = [
        (tmp_path / "missing", BagNotFoundError, "no such bag"),
        (tmp_path / "empty", BagFormatError, "empty"),
        (tmp_path / "text", BagFormatError, "not an MCAP file"),
        (tmp_path / "nomcap", BagNotFoundError, "no .mcap file"),
        (tmp_path / "plain.txt", BagFormatError, "not a bag"),
        (tmp_path / "hdr", BagFormatError, "header"),
    ]
    for path, exc, text in cases:
        for fn in (bag_info, recover_bag, count_messages, lambda p: list(read_bag(p))):
            with pytest.raises(exc, match=text) as err:
                fn(path)
            assert "\n" not in str(err.value) and str(path) in str(err.value)


def test_cli_info_and_recover(closed_bag, tmp_path, capsys):
    from kick_ros.cli.bag import main
    src, written = closed_bag
    mcap_path = _copy(src, tmp_path / "cli")
    assert main(["info", str(mcap_path.parent)]) == 0
    out = capsys.readouterr().out
    assert f"Messages:          {len(written)}" in out
    assert "Topic: /joint_states | Type: sensor_msgs/msg/JointState | Count: 200 |" in out
    assert "Duration:          0.399000000s" in out
    assert out == format_info(bag_info(mcap_path.parent)) + "\n"
    with open(mcap_path, "r+b") as fh:
        fh.truncate(os.path.getsize(mcap_path) // 2)
    assert main(["info", str(mcap_path.parent)]) == 0
    out = capsys.readouterr().out
    assert "cut off" in out and "metadata.yaml is out of date" in out
    assert main(["recover", str(mcap_path.parent)]) == 0
    out = capsys.readouterr().out.splitlines()
    # one line per kind of repair: the cut bytes, the summary, metadata.yaml; then the bag
    assert "recovered" in out[0]
    kinds = [line.split(":")[0].strip() for line in out[1:-1]]
    assert kinds[0] == "cut" and "summary" in kinds and "metadata.yaml" in kinds, out
    n = count_messages(mcap_path.parent)
    assert out[-1].startswith(f"  now: {sum(n.values())} messages")
    assert main(["recover", str(mcap_path.parent)]) == 0
    assert "already complete" in capsys.readouterr().out
    for argv in (["info", str(tmp_path / "nope")], ["recover", str(tmp_path)], ["frob"]):
        with pytest.raises(SystemExit) if argv == ["frob"] else _NoRaise() as ctx:
            code = main(argv)
        err = capsys.readouterr().err
        code = ctx.value.code if argv == ["frob"] else code
        assert code == 2 and err.count("\n") == 1 and "error" in err


def test_kick_main_dispatches_bag(closed_bag, capsys):
    main_mod = pytest.importorskip("kick_ros.cli.main")
    src, _ = closed_bag
    assert main_mod.main(["bag", "info", str(src)]) == 0
    assert "Topic: /effort_controller/commands" in capsys.readouterr().out


class _NoRaise:
    value = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False
