"""Streaming writer of MCAP files that ROS 2 tooling reads as rosbag2 recordings (ROS-free).

The layout is described in :mod:`panto_sim.recording.definitions`; the recorder node passes
serialized bytes and QoS as plain dicts. Every failure to write (disk full, read-only
location, I/O error) raises :class:`StorageError` with one line naming the file and the disk.
A file left without summary is repaired by :func:`panto_sim.recording.recover.recover`.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from dataclasses import dataclass

import yaml

from panto_sim.recording.definitions import (
    BAG_METADATA_VERSION,
    DEFAULT_CHUNK_SIZE,
    MESSAGE_ENCODING,
    PROFILE,
    ROSBAG2_METADATA,
    RUN_METADATA,
    SCHEMA_ENCODING,
    RecordingError,
    message_definition,
    normalize_type_name,
    type_hash,
)
from panto_sim.recording.qos import qos_profiles_yaml


class StorageError(RecordingError):
    """A recording that cannot be written; the message is one line naming file and disk."""


def mount_point(path: str) -> str:
    """The mount point of the file system holding ``path`` (or its nearest existing parent)."""
    probe = os.path.abspath(path)
    while not os.path.exists(probe):
        probe = os.path.dirname(probe)
    while not os.path.ismount(probe):
        probe = os.path.dirname(probe)
    return probe


def _size_text(size: float) -> str:
    for unit in ('B', 'KiB', 'MiB', 'GiB', 'TiB'):
        if size < 1024 or unit == 'TiB':
            return f'{size:.0f} {unit}' if unit == 'B' else f'{size:.1f} {unit}'
        size /= 1024.0
    return f'{size:.1f} TiB'


def describe_disk(path: str) -> str:
    """``disk <device> at <mount point>: <free> free of <size>`` for the disk of ``path``."""
    mount = mount_point(path)
    device = '?'
    try:
        with open('/proc/self/mounts', encoding='utf-8') as stream:
            for line in stream:
                fields = line.split()
                if len(fields) > 1 and fields[1] == mount:
                    device = fields[0]
    except OSError:
        pass
    try:
        stat = os.statvfs(mount)
        space = (f'{_size_text(stat.f_bavail * stat.f_frsize)} free of '
                 f'{_size_text(stat.f_blocks * stat.f_frsize)}')
    except OSError:
        space = 'size unknown'
    return f'disk {device} at {mount}: {space}'


def storage_error(path: str, exc: OSError) -> StorageError:
    """The one-line StorageError of an OSError raised writing ``path``."""
    reason = exc.strerror or type(exc).__name__
    return StorageError(f'cannot write {os.path.abspath(path)}: {reason} '
                        f'({describe_disk(path)})')


def sha256_file(path: str) -> str:
    """Hex SHA-256 of a file."""
    digest = hashlib.sha256()
    with open(path, 'rb') as stream:
        for block in iter(lambda: stream.read(1 << 20), b''):
            digest.update(block)
    return digest.hexdigest()


def _compression():
    from mcap.writer import CompressionType

    try:
        import zstandard  # noqa: F401
        return CompressionType.ZSTD, 'zstd'
    except ImportError:
        pass
    try:
        import lz4.frame  # noqa: F401
        return CompressionType.LZ4, 'lz4'
    except ImportError:
        return CompressionType.NONE, ''


@dataclass
class Topic:
    """A channel of the file being written."""

    name: str
    type_name: str
    channel_id: int
    qos_profiles: list
    type_hash: str
    count: int = 0


@dataclass
class _BagTimes:
    start: int | None = None
    end: int = 0
    count: int = 0


class Rosbag2McapWriter:
    """Streaming writer of a rosbag2-compatible MCAP file (memory bounded by one chunk).

    Parameters
    ----------
    path : str
        Output file (its directory is created).
    chunk_size : int
        Uncompressed chunk size [bytes] at which a chunk is compressed and written.
    compression : str, optional
        'zstd', 'lz4' or '' (default: zstd if available, else lz4, else none).
    library : str
        Writer identification stored in the MCAP header.

    Raises
    ------
    StorageError
        From any method, when the file cannot be written.
    """

    def __init__(self, path: str, chunk_size: int = DEFAULT_CHUNK_SIZE,
                 compression: str | None = None, library: str = 'panto_sim recording'):
        from mcap.writer import CompressionType, Writer

        self.path = path
        if compression is None:
            kind, self.compression = _compression()
        else:
            kinds = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4,
                     '': CompressionType.NONE, 'none': CompressionType.NONE}
            kind = kinds[compression]
            self.compression = '' if compression == 'none' else compression
        self._stream = None
        try:
            os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
            self._stream = open(path, 'wb')
            self._writer = Writer(self._stream, chunk_size=chunk_size, compression=kind)
            self._writer.start(profile=PROFILE, library=library)
            self._stream.flush()
        except OSError as exc:
            if self._stream is not None:        # nothing useful was written: no file left
                try:
                    self._stream.close()
                except OSError:
                    pass
                os.remove(path)
            raise storage_error(path, exc) from None
        self._schemas = {}
        self.topics = {}
        self._times = _BagTimes()
        self.closed = False
        self.custom_data = {}

    # -- registration -------------------------------------------------------------------
    def add_topic(self, name: str, type_name: str, qos_profiles=(), definition=None,
                  topic_type_hash=None) -> Topic:
        """Register a topic (schema on first use of its type); returns its Topic."""
        if name in self.topics:
            return self.topics[name]
        type_name = normalize_type_name(type_name)
        profiles = list(qos_profiles)
        digest = type_hash(type_name) if topic_type_hash is None else topic_type_hash
        try:
            schema_id = self._schemas.get(type_name)
            if schema_id is None:
                text = message_definition(type_name) if definition is None else definition
                schema_id = self._writer.register_schema(type_name, SCHEMA_ENCODING,
                                                         text.encode('utf-8'))
                self._schemas[type_name] = schema_id
            channel_id = self._writer.register_channel(
                name, MESSAGE_ENCODING, schema_id,
                {'offered_qos_profiles': qos_profiles_yaml(profiles),
                 'topic_type_hash': digest})
        except OSError as exc:
            raise storage_error(self.path, exc) from None
        topic = Topic(name, type_name, channel_id, profiles, digest)
        self.topics[name] = topic
        return topic

    # -- hot path -------------------------------------------------------------------------
    def write(self, topic: Topic, data: bytes, log_time: int, sequence: int = 0,
              publish_time: int | None = None) -> None:
        """Append one serialized message; publish time defaults to ``log_time`` [ns]."""
        try:
            self._writer.add_message(topic.channel_id, log_time, data,
                                     log_time if publish_time is None else publish_time,
                                     sequence)
        except OSError as exc:
            raise storage_error(self.path, exc) from None
        topic.count += 1
        times = self._times
        if times.start is None or log_time < times.start:
            times.start = log_time
        if log_time > times.end:
            times.end = log_time
        times.count += 1

    # -- run description ------------------------------------------------------------------
    def add_run_metadata(self, values: dict, name: str = RUN_METADATA) -> None:
        """Write a metadata record; values are stored as strings (dicts/lists as JSON)."""
        data = {str(k): v if isinstance(v, str) else json.dumps(v, sort_keys=True)
                for k, v in values.items()}
        try:
            self._writer.add_metadata(name, data)
            self._stream.flush()
        except OSError as exc:
            raise storage_error(self.path, exc) from None

    def add_attachment(self, name: str, data: bytes, media_type: str = 'text/csv',
                       log_time: int = 0, create_time: int | None = None) -> None:
        """Attach a file (e.g. the feedforward CSV)."""
        create_time = time.time_ns() if create_time is None else create_time
        try:
            self._writer.add_attachment(create_time, log_time, name, media_type, data)
            self._stream.flush()
        except OSError as exc:
            raise storage_error(self.path, exc) from None

    # -- durability -----------------------------------------------------------------------
    def flush(self) -> None:
        """Write the chunk in progress to the OS (survives a SIGKILL of this process)."""
        try:
            self._writer.flush()
        except OSError as exc:
            raise storage_error(self.path, exc) from None

    @property
    def message_count(self) -> int:
        return self._times.count

    def counts(self) -> dict:
        """Messages written per topic."""
        return {name: t.count for name, t in self.topics.items()}

    def bag_metadata(self) -> dict:
        """The rosbag2 bag metadata (version 9) of what has been written."""
        start = self._times.start or 0
        duration = max(self._times.end - start, 0)
        base = os.path.basename(self.path)
        topics = [{'topic_metadata': {
                       'name': t.name, 'type': t.type_name,
                       'serialization_format': MESSAGE_ENCODING,
                       'offered_qos_profiles': t.qos_profiles,
                       'type_description_hash': t.type_hash},
                   'message_count': t.count} for t in self.topics.values()]
        return {'version': BAG_METADATA_VERSION, 'storage_identifier': 'mcap',
                'duration': {'nanoseconds': duration},
                'starting_time': {'nanoseconds_since_epoch': start},
                'message_count': self._times.count,
                'topics_with_message_count': topics,
                'compression_format': '', 'compression_mode': '',
                'relative_file_paths': [base],
                'files': [{'path': base,
                           'starting_time': {'nanoseconds_since_epoch': start},
                           'duration': {'nanoseconds': duration},
                           'message_count': self._times.count}],
                'custom_data': {str(k): str(v) for k, v in self.custom_data.items()},
                'ros_distro': os.environ.get('ROS_DISTRO') or 'jazzy'}

    def close(self) -> None:
        """Write the rosbag2 metadata record and the summary, and close the file."""
        if self.closed:
            return
        try:
            self._writer.flush()
            text = yaml.safe_dump(self.bag_metadata(), sort_keys=False,
                                  default_flow_style=False)
            self._writer.add_metadata(ROSBAG2_METADATA, {'serialized_metadata': text})
            self._writer.finish()
            self._stream.close()
        except OSError as exc:
            self.abort()
            raise storage_error(self.path, exc) from None
        self.closed = True

    def abort(self) -> None:
        """Close the file without summary (it stays recoverable up to the last flush)."""
        if not self.closed:
            self.closed = True
            try:
                self._stream.close()
            except OSError:       # the buffered tail cannot be written either (disk full)
                pass
