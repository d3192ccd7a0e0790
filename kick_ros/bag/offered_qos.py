"""QoS profiles as rosbag2 stores them (``offered_qos_profiles``).

rosbag2 keeps, per topic, the list of QoS profiles its publishers offered, in two places:
the MCAP channel metadata key ``offered_qos_profiles`` (a YAML string) and
``metadata.yaml``. The encoding depends on the rosbag2 metadata version:

* version 8 (Humble/Iron readers): policies as the integer values of the rmw enums,
  and in ``metadata.yaml`` the whole list as one YAML *string*;
* version 9 (Jazzy, rosbag2 PR #1476): policies as lower-case names
  (``keep_last``, ``reliable``, ``transient_local``, ``automatic`` ...), and in
  ``metadata.yaml`` the list as a YAML *sequence*.

Durations are ``{sec, nsec}`` with ``sec = ns // 10**9`` and ``nsec = ns % 10**9``;
rmw's "infinite" is 9223372036 s 854775807 ns (what Fast DDS reports for a publisher
that set no deadline/lifespan/lease), "unspecified" is 0 s 0 ns.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Iterable, Mapping, Sequence

import yaml
from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness, QosReliability,
                                QosTime)
from rosbags.rosbag2.metadata import dump_qos_v9

from .errors import QosError
from .yamlstyle import dump_yaml

__all__ = [
    "QosProfile",
    "coerce_qos",
    "qos_to_mapping",
    "dump_qos_string",
    "parse_qos",
    "DURATION_INFINITE_NS",
]

DURATION_INFINITE_NS = 9223372036 * 10**9 + 854775807

# The policies' rmw enums as rosbags has them: value -> rosbag2 v9 name (lower case).
_ENUMS = {"history": QosHistory, "reliability": QosReliability, "durability": QosDurability,
          "liveliness": QosLiveliness}
_POLICIES = {name: {m.value: m.name.lower() for m in enum} for name, enum in _ENUMS.items()}
_DURATIONS = ("deadline", "lifespan", "liveliness_lease_duration")
_MAX_DURATION_NS = 2**63 - 1


@dataclass(frozen=True)
class QosProfile:
    """One offered QoS profile, policies as rmw enum values, durations in ns.

    Attributes:
        history: rmw history policy (0 system default, 1 keep last, 2 keep all, 3 unknown).
        depth: history depth (messages); 0 when unknown.
        reliability: rmw reliability (1 reliable, 2 best effort, ...).
        durability: rmw durability (1 transient local, 2 volatile, ...).
        deadline_ns: deadline in ns (0 unspecified).
        lifespan_ns: lifespan in ns (0 unspecified).
        liveliness: rmw liveliness (1 automatic, 3 manual by topic, ...).
        liveliness_lease_duration_ns: lease duration in ns (0 unspecified).
        avoid_ros_namespace_conventions: rmw flag.
    """

    history: int = 1
    depth: int = 10
    reliability: int = 1
    durability: int = 2
    deadline_ns: int = 0
    lifespan_ns: int = 0
    liveliness: int = 0
    liveliness_lease_duration_ns: int = 0
    avoid_ros_namespace_conventions: bool = False

    def __post_init__(self) -> None:
        for name, table in _POLICIES.items():
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value not in table:
                raise QosError(f"QoS {name}: expected one of {sorted(table)}, got {value!r}")
        if isinstance(self.depth, bool) or not isinstance(self.depth, int) or self.depth < 0:
            raise QosError(f"QoS depth: expected an integer >= 0, got {self.depth!r}")
        for name in ("deadline_ns", "lifespan_ns", "liveliness_lease_duration_ns"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or not (
                    0 <= value <= _MAX_DURATION_NS):
                raise QosError(f"QoS {name}: expected an integer in [0, 2^63-1] ns, got {value!r}")
        if not isinstance(self.avoid_ros_namespace_conventions, bool):
            raise QosError("QoS avoid_ros_namespace_conventions: expected a bool, got "
                           f"{self.avoid_ros_namespace_conventions!r}")

    def to_rosbags(self) -> Qos:
        """The same profile as rosbags' ``Qos``."""
        return Qos(QosHistory(self.history), self.depth, QosReliability(self.reliability),
                   QosDurability(self.durability), QosTime(*divmod(self.deadline_ns, 10**9)),
                   QosTime(*divmod(self.lifespan_ns, 10**9)), QosLiveliness(self.liveliness),
                   QosTime(*divmod(self.liveliness_lease_duration_ns, 10**9)),
                   self.avoid_ros_namespace_conventions)

    @classmethod
    def from_rclpy(cls, profile: Any) -> "QosProfile":
        """Convert an ``rclpy.qos.QoSProfile`` (e.g. ``TopicEndpointInfo.qos_profile``).

        Duck-typed, so this module does not import rclpy.
        """
        try:
            return cls(
                history=int(profile.history),
                depth=int(profile.depth),
                reliability=int(profile.reliability),
                durability=int(profile.durability),
                deadline_ns=int(profile.deadline.nanoseconds),
                lifespan_ns=int(profile.lifespan.nanoseconds),
                liveliness=int(profile.liveliness),
                liveliness_lease_duration_ns=int(profile.liveliness_lease_duration.nanoseconds),
                avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
            )
        except AttributeError as exc:
            raise QosError(f"QoS profile of type {type(profile).__name__} lacks a field: {exc}") \
                from None


def coerce_qos(profile: Any) -> QosProfile:
    """Return ``profile`` as a :class:`QosProfile` (accepts an rclpy QoSProfile too)."""
    if isinstance(profile, QosProfile):
        return profile
    if hasattr(profile, "reliability") and hasattr(profile, "deadline"):
        return QosProfile.from_rclpy(profile)
    raise QosError(f"QoS profile: expected QosProfile or rclpy QoSProfile, got "
                   f"{type(profile).__name__}")


def qos_to_mapping(profile: QosProfile, *, version: int) -> dict[str, Any]:
    """The rosbag2 mapping of one profile for metadata ``version`` (8: ints, 9: names):
    rosbags' v9 mapping, with the policies' enum values in place of their names for v8."""
    mapping: dict[str, Any] = dict(dump_qos_v9([profile.to_rosbags()])[0])
    if version < 9:
        mapping.update({name: getattr(profile, name) for name in _POLICIES})
    return mapping


def dump_qos_string(profiles: Sequence[QosProfile], *, version: int) -> str:
    """The YAML string rosbag2 stores in the MCAP channel metadata ``offered_qos_profiles``."""
    return dump_yaml([qos_to_mapping(p, version=version) for p in profiles])


def _parse_policy(name: str, value: Any) -> int:
    table = _POLICIES[name]
    if isinstance(value, int) and not isinstance(value, bool) and value in table:
        return value
    if isinstance(value, str):
        for key, text in table.items():
            if text == value.lower():
                return key
    raise QosError(f"QoS {name}: unknown value {value!r}")


def _parse_duration(name: str, value: Any) -> int:
    if not isinstance(value, Mapping) or "sec" not in value or "nsec" not in value:
        raise QosError(f"QoS {name}: expected a mapping with sec and nsec, got {value!r}")
    try:
        sec, nsec = int(value["sec"]), int(value["nsec"])
    except (TypeError, ValueError):
        raise QosError(f"QoS {name}: sec and nsec must be integers, got {value!r}") from None
    return min(sec * 1_000_000_000 + nsec, _MAX_DURATION_NS)


def parse_qos(value: str | Iterable[Mapping[str, Any]] | None) -> list[QosProfile]:
    """Parse ``offered_qos_profiles`` of any rosbag2 version (string or sequence)."""
    if value is None or value == "":
        return []
    items: Any = value
    if isinstance(value, str):
        try:
            items = yaml.safe_load(value)
        except yaml.YAMLError as exc:
            raise QosError(f"offered_qos_profiles is not valid YAML: {str(exc).splitlines()[0]}") \
                from None
        if items is None:
            return []
    if not isinstance(items, list):
        raise QosError(f"offered_qos_profiles: expected a list, got {type(items).__name__}")
    out = []
    for item in items:
        if not isinstance(item, Mapping):
            raise QosError(f"offered_qos_profiles: expected mappings, got {item!r}")
        try:
            out.append(QosProfile(
                history=_parse_policy("history", item["history"]),
                depth=int(item["depth"]),
                reliability=_parse_policy("reliability", item["reliability"]),
                durability=_parse_policy("durability", item["durability"]),
                deadline_ns=_parse_duration("deadline", item["deadline"]),
                lifespan_ns=_parse_duration("lifespan", item["lifespan"]),
                liveliness=_parse_policy("liveliness", item["liveliness"]),
                liveliness_lease_duration_ns=_parse_duration(
                    "liveliness_lease_duration", item["liveliness_lease_duration"]),
                avoid_ros_namespace_conventions=bool(item["avoid_ros_namespace_conventions"]),
            ))
        except KeyError as exc:
            raise QosError(f"offered_qos_profiles: missing key {exc}") from None
    return out
