"""rosbag2 ``metadata.yaml`` (and the copy rosbag2 keeps inside the MCAP file).

We write rosbag2 metadata **version 9** by default, the version ``ros2 bag record`` of
Jazzy writes (rosbag2 >= 0.26; the QoS policies are stored as names and, in
``metadata.yaml``, as a YAML sequence). Jazzy is the distribution this project targets
(its wheels here, a sourced Jazzy workspace elsewhere) and reads versions <= 9; rosbags
reads 8 and 9. Version 8 (``metadata_version=8``) is offered for Humble/Iron readers,
which cannot parse the version 9 QoS sequence: there the QoS list is a YAML string with
integer policies. The field set is otherwise the same: version 6 added ``custom_data``,
7 ``type_description_hash``, 8 ``ros_distro``, 9 changed the QoS encoding.

Inside the MCAP, rosbag2's storage plugin also writes a Metadata record named ``rosbag2``
whose key ``serialized_metadata`` holds this document without its root key; a Jazzy
reader takes the metadata version from it to decode the channels' QoS strings, so the
writer puts one at the start of the file (a crashed file has it too) and one at close.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Mapping

import yaml

from .errors import BagFormatError
from .offered_qos import QosProfile, dump_qos_string, parse_qos, qos_to_mapping
from .yamlstyle import dump_yaml

__all__ = [
    "METADATA_VERSIONS",
    "TopicRecord",
    "BagSummary",
    "metadata_document",
    "write_metadata_yaml",
    "read_metadata_yaml",
    "serialized_metadata",
]

METADATA_VERSIONS = (8, 9)


@dataclass
class TopicRecord:
    """One topic of a bag: name, type, serialisation, offered QoS, hash and count."""

    name: str
    type: str
    offered_qos: List[QosProfile] = field(default_factory=list)
    type_description_hash: str = ""
    serialization_format: str = "cdr"
    message_count: int = 0


@dataclass
class BagSummary:
    """The content of ``metadata.yaml`` (times in ns)."""

    version: int
    file_name: str
    topics: List[TopicRecord]
    message_count: int
    starting_time_ns: int
    duration_ns: int
    ros_distro: str
    custom_data: Dict[str, str] = field(default_factory=dict)
    compression_format: str = ""
    compression_mode: str = ""


def _topic_mapping(topic: TopicRecord, version: int) -> Dict[str, Any]:
    qos: Any
    if version >= 9:
        qos = [qos_to_mapping(q, version=version) for q in topic.offered_qos]
    else:
        qos = dump_qos_string(topic.offered_qos, version=version)
    return {
        "topic_metadata": {
            "name": topic.name,
            "type": topic.type,
            "serialization_format": topic.serialization_format,
            "offered_qos_profiles": qos,
            "type_description_hash": topic.type_description_hash,
        },
        "message_count": topic.message_count,
    }


def metadata_document(summary: BagSummary) -> Dict[str, Any]:
    """The ``rosbag2_bagfile_information`` mapping, keys in rosbag2's order."""
    v = summary.version
    return {
        "version": v,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": summary.duration_ns},
        "starting_time": {"nanoseconds_since_epoch": summary.starting_time_ns},
        "message_count": summary.message_count,
        "topics_with_message_count": [_topic_mapping(t, v) for t in summary.topics],
        "compression_format": summary.compression_format,
        "compression_mode": summary.compression_mode,
        "relative_file_paths": [summary.file_name],
        "files": [{
            "path": summary.file_name,
            "starting_time": {"nanoseconds_since_epoch": summary.starting_time_ns},
            "duration": {"nanoseconds": summary.duration_ns},
            "message_count": summary.message_count,
        }],
        "custom_data": dict(summary.custom_data) if summary.custom_data else None,
        "ros_distro": summary.ros_distro,
    }


def serialized_metadata(summary: BagSummary) -> str:
    """The ``serialized_metadata`` value of the MCAP ``rosbag2`` Metadata record."""
    return dump_yaml(metadata_document(summary))


def write_metadata_yaml(folder: Path, summary: BagSummary) -> Path:
    """Write ``folder/metadata.yaml`` atomically (temporary file, then rename)."""
    text = dump_yaml({"rosbag2_bagfile_information": metadata_document(summary)}) + "\n"
    path = folder / "metadata.yaml"
    tmp = folder / ".metadata.yaml.tmp"
    with open(tmp, "w", encoding="utf-8") as fh:
        fh.write(text)
    os.replace(tmp, path)
    return path


def _get(doc: Mapping[str, Any], key: str, where: str) -> Any:
    if not isinstance(doc, Mapping) or key not in doc:
        raise BagFormatError(f"{where}: missing key {key!r}")
    return doc[key]


def parse_document(doc: Any, *, where: str) -> BagSummary:
    """Parse a ``rosbag2_bagfile_information`` mapping of version <= 9."""
    version = _get(doc, "version", where)
    if not isinstance(version, int) or not 1 <= version <= 9:
        raise BagFormatError(f"{where}: unsupported rosbag2 metadata version {version!r}")
    files = _get(doc, "relative_file_paths", where)
    topics = []
    for item in _get(doc, "topics_with_message_count", where) or []:
        meta = _get(item, "topic_metadata", where)
        topics.append(TopicRecord(
            name=str(_get(meta, "name", where)),
            type=str(_get(meta, "type", where)),
            serialization_format=str(meta.get("serialization_format", "cdr")),
            offered_qos=parse_qos(meta.get("offered_qos_profiles")),
            type_description_hash=str(meta.get("type_description_hash", "") or ""),
            message_count=int(_get(item, "message_count", where)),
        ))
    custom = doc.get("custom_data") or {}
    return BagSummary(
        version=version,
        file_name=str(files[0]) if files else "",
        topics=topics,
        message_count=int(_get(doc, "message_count", where)),
        starting_time_ns=int(_get(_get(doc, "starting_time", where), "nanoseconds_since_epoch",
                                  where)),
        duration_ns=int(_get(_get(doc, "duration", where), "nanoseconds", where)),
        ros_distro=str(doc.get("ros_distro", "") or ""),
        custom_data={str(k): str(v) for k, v in dict(custom).items()},
        compression_format=str(doc.get("compression_format", "") or ""),
        compression_mode=str(doc.get("compression_mode", "") or ""),
    )


def read_metadata_yaml(folder: Path) -> BagSummary:
    """Read ``folder/metadata.yaml``; raises :class:`BagFormatError` on a malformed file."""
    path = folder / "metadata.yaml"
    try:
        doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise BagFormatError(f"{path}: cannot read: {exc.strerror}") from None
    except yaml.YAMLError as exc:
        raise BagFormatError(f"{path}: not valid YAML: {str(exc).splitlines()[0]}") from None
    return parse_document(_get(doc, "rosbag2_bagfile_information", str(path)), where=str(path))

