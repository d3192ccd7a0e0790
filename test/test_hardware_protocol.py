"""The MIT-mode CAN protocol against its documented bit layout, and the motor description.

Known vectors are worked by hand from the layout in kick_ros/hardware/protocol.py (the
mini-cheetah firmware's CAN_com.cpp): e.g. p = 1 rad on [-12.5, 12.5] is
int(13.5 * 65535 / 25) = 35388 = 0x8A3C.
"""
from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from kick_ros.core.errors import FrameError, HardwareConfigError
from kick_ros.hardware.motors import load_motors, motors_from_mapping
from kick_ros.hardware.protocol import (ENTER_MOTOR_MODE, EXIT_MOTOR_MODE, SET_ZERO,
                                        MotorRanges, Special, decode_command, decode_reply,
                                        encode_command, encode_reply, float_to_uint,
                                        special_frame, uint_to_float)
from kick_ros.hardware.sensors import (decode_rail, decode_toe_force, encode_rail,
                                       encode_toe_force)

R = MotorRanges(p_max=12.5, v_max=250.0, t_max=12.0, kp_max=500.0, kd_max=5.0)


def test_special_frames_are_the_documented_bytes():
    assert ENTER_MOTOR_MODE == bytes.fromhex("fffffffffffffffc")
    assert EXIT_MOTOR_MODE == bytes.fromhex("fffffffffffffffd")
    assert SET_ZERO == bytes.fromhex("fffffffffffffffe")
    assert special_frame(ENTER_MOTOR_MODE) is Special.ENTER
    assert special_frame(bytes.fromhex("7fff7ff0000007ff")) is None
    with pytest.raises(FrameError):
        decode_command(EXIT_MOTOR_MODE, R)


@pytest.mark.parametrize("fields, hex_", [
    # p 0x7FFF, v 0x7FF, kp 0, kd 0, t 0x7FF: zero everything
    (dict(p_des=0.0, v_des=0.0, kp=0.0, kd=0.0, t_ff=0.0), "7fff7ff0000007ff"),
    # p 1 -> 0x8A3C, v -10 -> 0x7AD, kp 100 -> 0x333, kd 1 -> 0x333, t 3 -> 0x9FF
    (dict(p_des=1.0, v_des=-10.0, kp=100.0, kd=1.0, t_ff=3.0), "8a3c7ad3333339ff"),
    # the tops of the ranges: every bit set; beyond them: clamped (saturation)
    (dict(p_des=12.5, v_des=250.0, kp=500.0, kd=5.0, t_ff=12.0), "ffffffffffffffff"),
    (dict(p_des=99.0, v_des=1e4, kp=1e4, kd=99.0, t_ff=99.0), "ffffffffffffffff"),
    (dict(p_des=-99.0, v_des=-1e4, kp=-1.0, kd=-1.0, t_ff=-99.0), "0000000000000000"),
])
def test_command_known_vectors(fields, hex_):
    assert encode_command(**fields, ranges=R).hex() == hex_


def test_reply_known_vector_and_round_trip():
    # id 2; p -1 -> 0x75C2, v 20 -> 0x8A3, t -0.5 -> 0x7AA
    data = encode_reply(2, position=-1.0, velocity=20.0, torque=-0.5, ranges=R)
    assert data.hex() == "0275c28a37aa"
    r = decode_reply(data, R)
    assert r.motor_id == 2 and not r.saturated
    assert abs(r.position + 1.0) <= 25 / 65535 and abs(r.velocity - 20.0) <= 500 / 4095
    assert abs(r.torque + 0.5) <= 24 / 4095


def test_zero_torque_is_not_a_code():
    # 2^12 - 1 steps over a symmetric range: 0 N m truncates to code 2047 = -t_max / 4095
    assert float_to_uint(0.0, -12.0, 12.0, 12) == 2047
    assert decode_command(encode_command(p_des=0, v_des=0, kp=0, kd=0, t_ff=0, ranges=R),
                          R).t_ff == pytest.approx(-12.0 / 4095, abs=1e-15)


def test_saturated_reply_is_flagged():
    r = decode_reply(encode_reply(1, position=40.0, velocity=0.0, torque=0.0, ranges=R), R)
    assert r.saturated and r.position == 12.5


@pytest.mark.parametrize("bad, length", [(b"\x00" * 5, 5), (b"\x00" * 7, 7), (b"", 0)])
def test_wrong_lengths_are_frame_errors(bad, length):
    with pytest.raises(FrameError, match=f"{length} bytes"):
        decode_reply(bad, R)
    with pytest.raises(FrameError):
        decode_command(bad, R)


finite = st.floats(allow_nan=False, allow_infinity=False, width=32)


@settings(max_examples=300, deadline=None)
@given(p=finite.filter(lambda x: abs(x) <= 12.5), v=finite.filter(lambda x: abs(x) <= 250),
       kp=finite.filter(lambda x: 0 <= x <= 500), kd=finite.filter(lambda x: 0 <= x <= 5),
       t=finite.filter(lambda x: abs(x) <= 12))
def test_command_round_trip_within_one_step_below(p, v, kp, kd, t):
    c = decode_command(encode_command(p_des=p, v_des=v, kp=kp, kd=kd, t_ff=t, ranges=R), R)
    # truncation: the decoded value is at most one step below the sent one, never above
    for sent, got, step in ((p, c.p_des, 25 / 65535), (v, c.v_des, 500 / 4095),
                            (kp, c.kp, 500 / 4095), (kd, c.kd, 5 / 4095), (t, c.t_ff, 24 / 4095)):
        assert sent - step - 1e-9 <= got <= sent + 1e-9


@settings(max_examples=200, deadline=None)
@given(code=st.integers(0, 4095))
def test_every_code_decodes_and_encodes_back(code):
    x = uint_to_float(code, -12.0, 12.0, 12)
    assert float_to_uint(x + 1e-9, -12.0, 12.0, 12) == code


def test_sensor_frames_round_trip():
    y, dy = decode_rail(encode_rail(0.6624912, -1.5536283))
    assert abs(y - 0.6624912) <= 0.5e-6 and abs(dy + 1.5536283) <= 0.5e-6
    fx, fy = decode_toe_force(encode_toe_force(-123.4567, 11882.4106))
    assert abs(fx + 123.4567) <= 0.5e-3 and abs(fy - 11882.4106) <= 0.5e-3
    with pytest.raises(FrameError):
        decode_rail(b"\x00" * 6)


# ---------------------------------------------------------------------------- motors.yaml
def _doc(**ankle):
    motor = dict(can_id=1, direction=1, gear_ratio=1.0, zero_offset_rad=0.0, p_max_rad=12.5,
                 v_max_radps=250.0, t_max_nm=12.0, torque_limit_nm=10.0)
    motors = {"ankle": {**motor, **ankle}, "knee": {**motor, "can_id": 2},
              "hip": {**motor, "can_id": 3}}
    return {"bus": {"interface": "socketcan", "channel": "can0"}, "motors": motors}


def test_shipped_motors_file_loads():
    cfg = load_motors("config/motors.yaml")
    assert [m.joint for m in cfg.motors] == ["ankle", "knee", "hip"]
    assert [m.can_id for m in cfg.motors] == [1, 2, 3]


def test_direction_gear_and_offset_map_both_ways():
    m = motors_from_mapping(_doc(direction=-1, gear_ratio=6.0, zero_offset_rad=0.3)).motor("ankle")
    # the motor turns 6x the joint, the other way, and reads 0 at theta = 0.3
    assert m.joint_position(-6.0) == pytest.approx(1.3)
    assert m.motor_position(1.3) == pytest.approx(-6.0)
    assert m.joint_velocity(12.0) == pytest.approx(-2.0) and m.motor_velocity(-2.0) == 12.0
    # an ideal gearbox: joint torque = 6 x motor torque, power conserved
    assert m.joint_torque(0.5) == pytest.approx(-3.0) and m.motor_torque(-3.0) == 0.5
    assert m.joint_torque(0.5) * m.joint_velocity(12.0) == pytest.approx(0.5 * 12.0)


@pytest.mark.parametrize("change, message", [
    (dict(can_id=2), "also motors.ankle"),
    (dict(direction=0), "direction"),
    (dict(torque_limit_nm=20.0), "exceeds the driver's range"),
    (dict(gear_ratio=-1.0), "gear_ratio"),
    (dict(p_max_rad=math.inf), "p_max_rad"),
    (dict(colour="red"), "unknown key"),
    (dict(can_id=0), r"outside \[1, 2047\]"),
])
def test_bad_motor_descriptions_name_the_key(change, message):
    with pytest.raises(HardwareConfigError, match=message):
        motors_from_mapping(_doc(**change))


def test_missing_key_and_missing_file():
    doc = _doc()
    del doc["motors"]["hip"]["t_max_nm"]
    with pytest.raises(HardwareConfigError, match="motors.hip.t_max_nm: missing"):
        motors_from_mapping(doc)
    with pytest.raises(HardwareConfigError, match="cannot read"):
        load_motors("/nonexistent/motors.yaml")


@pytest.mark.parametrize("argv, message", [
    (["--can-latency-ms", "-1"], "--can-latency-ms: must be >= 0"),
    (["--plan", "/nonexistent/plan.yaml"], "cannot read plan"),
    (["--motors", "/nonexistent/motors.yaml"], "cannot read"),
    (["--port", "70000"], "--port: 70000 is outside"),
    (["--priority", "100"], "--priority: 100 is outside [0, 99]"),
    (["--interface", "kick_loopback"], "--channel: the kick_loopback bus needs a directory"),
    (["--channel", "/proc/no/such/dir"], "cannot open the CAN bus kick_loopback:/proc/no/such/dir"),
])
def test_emulated_rig_bad_input_is_one_line_and_exit_2(argv, message, capsys):
    from kick_ros.hardware.rig import main

    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1
