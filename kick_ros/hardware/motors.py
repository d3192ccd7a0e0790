"""The leg's motors as ``config/motors.yaml`` describes them, and the joint <-> motor maps.

A motor sits at one joint and its encoder measures that joint's **relative** angle
(model.md: ``theta_i = phi_i - phi_{i+1}``, the ankle motor measures ``theta_ankle``, the
knee motor ``theta_knee``, the hip motor ``theta_hip = phi_3``). With ``direction`` d (+1
or -1: the motor's positive sense against the joint's), ``gear_ratio`` g (motor turns per
joint turn; 1 for drivers such as the AK series that report the output shaft) and
``zero_offset_rad`` z (the joint angle at which the motor reads 0, e.g. the posture in
which ``set zero`` was sent)::

    theta = d p / g + z         dtheta = d v / g         tau_joint = d g t
    p = d g (theta - z)         v = d g dtheta           t = d tau_joint / g

(p, v, t: the motor's position, velocity, torque as the protocol carries them; an ideal
gearbox: no friction, no backlash). ``torque_limit_nm`` is a joint torque; it must fit in
the driver's range (``<= t_max_nm g``), so the bridge's clamp, not the driver's, binds.

File format (plain YAML, every key required unless marked)::

    bus:                      # default bus of every motor (python-can arguments)
      interface: socketcan    #   python-can interface name
      channel: can0           #   its channel
      bitrate: 1000000        #   optional, bit/s
    master_id: 0              # optional, the id the drivers reply to (0 on the AK series)
    motors:                   # exactly ankle, knee, hip
      ankle:
        can_id: 1
        interface: socketcan  # optional, else the bus's
        channel: can0         # optional, else the bus's
        direction: 1
        gear_ratio: 1.0
        zero_offset_rad: 0.0
        p_max_rad: 12.5       # the driver's ranges (its firmware's P_MAX, V_MAX, T_MAX)
        v_max_radps: 250.0
        t_max_nm: 12.0
        kp_max: 500.0         # optional
        kd_max: 5.0           # optional
        torque_limit_nm: 10.0
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import yaml

from ..contract import PLAN_JOINTS
from ..core.errors import HardwareConfigError
from .protocol import MotorRanges

__all__ = ["BusConfig", "HardwareConfig", "JOINTS", "MotorConfig", "default_motors_file",
           "load_motors", "motors_from_mapping"]

#: The motor joints, in the order of the torque commands (the contract's).
JOINTS = PLAN_JOINTS
_MOTOR_KEYS = {"can_id", "interface", "channel", "bitrate", "direction", "gear_ratio",
               "zero_offset_rad", "p_max_rad", "v_max_radps", "t_max_nm", "kp_max", "kd_max",
               "torque_limit_nm"}
_OPTIONAL = {"interface", "channel", "bitrate", "kp_max", "kd_max"}


@dataclass(frozen=True)
class BusConfig:
    """One CAN bus as python-can opens it: ``can.Bus(interface=..., channel=..., **extra)``."""

    interface: str
    channel: str
    bitrate: int | None = None

    def key(self) -> tuple[str, str]:
        """What identifies the bus (motors with the same key share one ``can.Bus``)."""
        return self.interface, self.channel


@dataclass(frozen=True)
class MotorConfig:
    """One motor (see the module docstring for the maps)."""

    joint: str
    can_id: int
    bus: BusConfig
    direction: int
    gear_ratio: float
    zero_offset_rad: float
    ranges: MotorRanges
    torque_limit_nm: float

    # joint side <- motor side
    def joint_position(self, p: float) -> float:
        """Joint angle in rad from the motor position ``p``."""
        return self.direction * p / self.gear_ratio + self.zero_offset_rad

    def joint_velocity(self, v: float) -> float:
        """Joint rate in rad/s from the motor velocity ``v``."""
        return self.direction * v / self.gear_ratio

    def joint_torque(self, t: float) -> float:
        """Joint torque in N m from the motor torque ``t``."""
        return self.direction * self.gear_ratio * t

    # motor side <- joint side
    def motor_position(self, theta: float) -> float:
        """Motor position from the joint angle ``theta`` (rad)."""
        return self.direction * self.gear_ratio * (theta - self.zero_offset_rad)

    def motor_velocity(self, dtheta: float) -> float:
        """Motor velocity from the joint rate (rad/s)."""
        return self.direction * self.gear_ratio * dtheta

    def motor_torque(self, tau: float) -> float:
        """Motor torque from the joint torque ``tau`` (N m)."""
        return self.direction * tau / self.gear_ratio

    def clamp(self, tau: float) -> float:
        """``tau`` (joint, N m) clamped to ``[-torque_limit_nm, torque_limit_nm]``."""
        return min(max(tau, -self.torque_limit_nm), self.torque_limit_nm)


@dataclass(frozen=True)
class HardwareConfig:
    """The motors of the leg (ankle, knee, hip, in that order) and the default bus."""

    bus: BusConfig
    motors: tuple[MotorConfig, ...]
    master_id: int = 0

    def motor(self, joint: str) -> MotorConfig:
        """The motor at ``joint``."""
        for m in self.motors:
            if m.joint == joint:
                return m
        raise KeyError(joint)

    def with_bus(self, bus: BusConfig) -> "HardwareConfig":
        """Every motor moved onto ``bus`` (the emulated rig's, or a lab's override)."""
        motors = tuple(MotorConfig(m.joint, m.can_id, bus, m.direction, m.gear_ratio,
                                   m.zero_offset_rad, m.ranges, m.torque_limit_nm)
                       for m in self.motors)
        return HardwareConfig(bus=bus, motors=motors, master_id=self.master_id)


def _number(where: str, value: Any, *, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise HardwareConfigError(f"{where}: expected a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise HardwareConfigError(f"{where}: must be finite, got {value}")
    if positive and value <= 0.0:
        raise HardwareConfigError(f"{where}: must be > 0, got {value:g}")
    return value


def _integer(where: str, value: Any, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise HardwareConfigError(f"{where}: expected an integer, got {value!r}")
    if not lo <= value <= hi:
        raise HardwareConfigError(f"{where}: {value} is outside [{lo}, {hi}]")
    return int(value)


def _text(where: str, value: Any) -> str:
    if not isinstance(value, str) or not value:
        raise HardwareConfigError(f"{where}: expected a non-empty string, got {value!r}")
    return value


def _bus(where: str, doc: Any, default: BusConfig | None = None) -> BusConfig:
    if not isinstance(doc, Mapping):
        raise HardwareConfigError(f"{where}: expected a mapping, got {doc!r}")
    unknown = set(doc) - {"interface", "channel", "bitrate"}
    if unknown:
        raise HardwareConfigError(f"{where}.{sorted(unknown)[0]}: unknown key")
    if default is None:
        for key in ("interface", "channel"):
            if key not in doc:
                raise HardwareConfigError(f"{where}.{key}: missing")
    interface = _text(f"{where}.interface", doc.get("interface", default and default.interface))
    channel = doc.get("channel", default and default.channel)
    channel = _text(f"{where}.channel", str(channel) if isinstance(channel, int) else channel)
    bitrate = doc.get("bitrate", default.bitrate if default else None)
    if bitrate is not None:
        bitrate = _integer(f"{where}.bitrate", bitrate, 10_000, 8_000_000)
    return BusConfig(interface, channel, bitrate)


def motors_from_mapping(doc: Any, *, source: str = "motors") -> HardwareConfig:
    """A :class:`HardwareConfig` from the parsed YAML; HardwareConfigError names the key."""
    if not isinstance(doc, Mapping):
        raise HardwareConfigError(f"{source}: expected a mapping with bus and motors")
    unknown = set(doc) - {"bus", "motors", "master_id"}
    if unknown:
        raise HardwareConfigError(f"{source}: {sorted(unknown)[0]}: unknown key "
                                  "(known: bus, master_id, motors)")
    if "bus" not in doc:
        raise HardwareConfigError(f"{source}: bus: missing")
    bus = _bus("bus", doc["bus"])
    master_id = _integer("master_id", doc.get("master_id", 0), 0, 0x7FF)
    motors_doc = doc.get("motors")
    if not isinstance(motors_doc, Mapping):
        raise HardwareConfigError(f"{source}: motors: expected a mapping of ankle, knee, hip")
    if set(motors_doc) != set(JOINTS):
        raise HardwareConfigError(f"motors: expected exactly {', '.join(JOINTS)}, got "
                                  f"{', '.join(map(str, motors_doc)) or 'none'}")
    motors = []
    for joint in JOINTS:
        m = motors_doc[joint]
        where = f"motors.{joint}"
        if not isinstance(m, Mapping):
            raise HardwareConfigError(f"{where}: expected a mapping")
        unknown = set(m) - _MOTOR_KEYS
        if unknown:
            raise HardwareConfigError(f"{where}.{sorted(unknown)[0]}: unknown key")
        for key in sorted(_MOTOR_KEYS - _OPTIONAL):
            if key not in m:
                raise HardwareConfigError(f"{where}.{key}: missing")
        motor_bus = _bus(where, {k: m[k] for k in ("interface", "channel", "bitrate")
                                 if k in m}, bus)
        direction = _integer(f"{where}.direction", m["direction"], -1, 1)
        if direction == 0:
            raise HardwareConfigError(f"{where}.direction: must be 1 or -1, got 0")
        ranges = MotorRanges(p_max=_number(f"{where}.p_max_rad", m["p_max_rad"], positive=True),
                             v_max=_number(f"{where}.v_max_radps", m["v_max_radps"],
                                           positive=True),
                             t_max=_number(f"{where}.t_max_nm", m["t_max_nm"], positive=True),
                             kp_max=_number(f"{where}.kp_max", m.get("kp_max", 500.0),
                                            positive=True),
                             kd_max=_number(f"{where}.kd_max", m.get("kd_max", 5.0),
                                            positive=True))
        gear = _number(f"{where}.gear_ratio", m["gear_ratio"], positive=True)
        limit = _number(f"{where}.torque_limit_nm", m["torque_limit_nm"], positive=True)
        if limit > ranges.t_max * gear * (1 + 1e-12):
            raise HardwareConfigError(
                f"{where}.torque_limit_nm: {limit:g} N m exceeds the driver's range "
                f"t_max_nm * gear_ratio = {ranges.t_max * gear:g} N m")
        motors.append(MotorConfig(
            joint=joint, can_id=_integer(f"{where}.can_id", m["can_id"], 1, 0x7FF),
            bus=motor_bus, direction=direction, gear_ratio=gear,
            zero_offset_rad=_number(f"{where}.zero_offset_rad", m["zero_offset_rad"]),
            ranges=ranges, torque_limit_nm=limit))
    seen: dict[tuple[str, str, int], str] = {}
    for m in motors:
        key = (*m.bus.key(), m.can_id)
        if key in seen:
            raise HardwareConfigError(f"motors.{m.joint}.can_id: {m.can_id} is also "
                                      f"motors.{seen[key]}'s on {m.bus.channel}")
        if m.can_id == master_id:
            raise HardwareConfigError(f"motors.{m.joint}.can_id: {m.can_id} is the master_id")
        seen[key] = m.joint
    return HardwareConfig(bus=bus, motors=tuple(motors), master_id=master_id)


def default_motors_file() -> Path:
    """The package's config/motors.yaml (the leg's motors unless a node is given another)."""
    from .files import package_file

    return package_file("config/motors.yaml")


def load_motors(path: str | Path) -> HardwareConfig:
    """Read ``config/motors.yaml`` (or another file of that format)."""
    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise HardwareConfigError(f"{path}: cannot read: {exc.strerror or exc}") from None
    except yaml.YAMLError as exc:
        raise HardwareConfigError(f"{path}: not valid YAML: {' '.join(str(exc).split())}") \
            from None
    try:
        return motors_from_mapping(doc, source=str(path))
    except HardwareConfigError as exc:
        raise HardwareConfigError(f"{path}: {exc}") from None
