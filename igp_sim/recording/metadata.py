"""rosbag2's bag metadata (version 9, Jazzy): the ``rosbag2`` MCAP record and ``metadata.yaml``.

rosbag2's MCAP storage writes the YAML of ``BagMetadata`` into a Metadata record named
``rosbag2`` under the key ``serialized_metadata``; a split bag's folder also holds it, wrapped
in ``rosbag2_bagfile_information``, as ``metadata.yaml``. The reader decodes the record, so it
must be complete; message counts and times are then taken from the file's Statistics record.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml

from igp_sim.recording.qos import QosProfile

__all__ = ['METADATA_VERSION', 'TopicMetadata', 'TopicInformation', 'FileInformation',
           'BagMetadata', 'write_metadata_yaml', 'ROS_DISTRO']

#: The rosbag2 metadata version of ROS 2 Jazzy (QoS policies written as strings).
METADATA_VERSION = 9
ROS_DISTRO = os.environ.get('ROS_DISTRO', 'jazzy') or 'jazzy'


@dataclasses.dataclass(frozen=True)
class TopicMetadata:
    """A recorded topic: name, ``pkg/msg/Type``, ``cdr``, offered QoS and RIHS01 type hash."""

    name: str
    type: str
    serialization_format: str = 'cdr'
    offered_qos_profiles: tuple[QosProfile, ...] = ()
    type_description_hash: str = ''

    def as_yaml_dict(self) -> dict[str, Any]:
        """Version-9 mapping (QoS as a YAML sequence, not a string)."""
        return {
            'name': self.name,
            'type': self.type,
            'serialization_format': self.serialization_format,
            'offered_qos_profiles': [p.as_yaml_dict() for p in self.offered_qos_profiles],
            'type_description_hash': self.type_description_hash,
        }


@dataclasses.dataclass(frozen=True)
class TopicInformation:
    """A topic and how many messages it has."""

    topic_metadata: TopicMetadata
    message_count: int


@dataclasses.dataclass(frozen=True)
class FileInformation:
    """One file of a bag: ``path`` relative to the bag folder, times in ns."""

    path: str
    starting_time: int
    duration: int
    message_count: int


@dataclasses.dataclass
class BagMetadata:
    """``rosbag2_storage::BagMetadata``; times in ns since the epoch, durations in ns."""

    starting_time: int = 0
    duration: int = 0
    message_count: int = 0
    topics_with_message_count: Sequence[TopicInformation] = ()
    relative_file_paths: Sequence[str] = ()
    files: Sequence[FileInformation] = ()
    custom_data: dict[str, str] = dataclasses.field(default_factory=dict)
    compression_format: str = ''
    compression_mode: str = ''
    storage_identifier: str = 'mcap'
    ros_distro: str = ROS_DISTRO
    version: int = METADATA_VERSION

    def as_yaml_dict(self) -> dict[str, Any]:
        """The mapping rosbag2's ``convert<BagMetadata>::encode`` writes."""
        return {
            'version': self.version,
            'storage_identifier': self.storage_identifier,
            'duration': {'nanoseconds': int(self.duration)},
            'starting_time': {'nanoseconds_since_epoch': int(self.starting_time)},
            'message_count': int(self.message_count),
            'topics_with_message_count': [
                {'topic_metadata': t.topic_metadata.as_yaml_dict(),
                 'message_count': int(t.message_count)}
                for t in self.topics_with_message_count],
            'compression_format': self.compression_format,
            'compression_mode': self.compression_mode,
            'relative_file_paths': list(self.relative_file_paths),
            'files': [{'path': f.path,
                       'starting_time': {'nanoseconds_since_epoch': int(f.starting_time)},
                       'duration': {'nanoseconds': int(f.duration)},
                       'message_count': int(f.message_count)} for f in self.files],
            'custom_data': {str(k): str(v) for k, v in self.custom_data.items()},
            'ros_distro': self.ros_distro,
        }

    def to_yaml(self) -> str:
        """``serialized_metadata`` of the ``rosbag2`` MCAP record."""
        return yaml.safe_dump(self.as_yaml_dict(), sort_keys=False, default_flow_style=False)

    def mcap_record(self) -> dict[str, str]:
        """Key/value pairs of the ``rosbag2`` Metadata record."""
        return {'serialized_metadata': self.to_yaml(), 'ROS_DISTRO': self.ros_distro}


def write_metadata_yaml(folder: Path, metadata: BagMetadata) -> Path:
    """Write ``folder/metadata.yaml`` atomically (temporary file, fsync, rename)."""
    path = folder / 'metadata.yaml'
    tmp = folder / '.metadata.yaml.tmp'
    text = yaml.safe_dump({'rosbag2_bagfile_information': metadata.as_yaml_dict()},
                          sort_keys=False, default_flow_style=False)
    with open(tmp, 'w', encoding='utf-8') as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    return path
