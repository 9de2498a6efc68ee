"""MCAP files that ROS 2 tooling reads as rosbag2 recordings, written and recovered.

The file layout is the one ``rosbag2_storage_mcap`` (ROS 2 Jazzy) writes:

* header profile ``ros2``;
* one schema per message type, encoding ``ros2msg``, holding the full definition text: the
  type's ``.msg`` file followed by each dependency (depth first, sorted, each once) as a
  section ``====...====\\nMSG: pkg/Type\\n<text>``, the ``.msg`` files taken from the
  packages' share directories through the ament index;
* one channel per topic, message encoding ``cdr``, channel metadata ``offered_qos_profiles``
  (the publishers' QoS as the YAML sequence rosbag2 writes, metadata version 9: policies as
  strings, durations as ``sec``/``nsec``) and ``topic_type_hash`` (``RIHS01_...``, from the
  type description ``share/<pkg>/msg/<Type>.json``);
* messages as serialized CDR bytes, log time = publish time = the message's simulation stamp;
* chunked and compressed (zstd, else lz4, else none) with message indexes and a summary
  (statistics, chunk/metadata/attachment indexes);
* at the end, the ``rosbag2`` metadata record whose ``serialized_metadata`` is the bag
  metadata (version 9) YAML, as ``ros2 bag info`` reads it.

panto adds a metadata record ``panto_run`` (run parameters as JSON, mode, controller,
feedforward file path and digest) and the feedforward file as an attachment, so that a run
can be re-simulated from the file alone.

This module is ROS-free: the recorder node passes serialized bytes and QoS as plain dicts.
A file left without summary by a killed recorder is repaired by :func:`recover`
(``scripts/panto recover BROKEN.mcap -o FIXED.mcap``).
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import struct
import time
from dataclasses import dataclass

MCAP_MAGIC = b'\x89MCAP0\r\n'
PROFILE = 'ros2'
SCHEMA_ENCODING = 'ros2msg'
MESSAGE_ENCODING = 'cdr'
ROSBAG2_METADATA = 'rosbag2'
RUN_METADATA = 'panto_run'
BAG_METADATA_VERSION = 9
DEFAULT_CHUNK_SIZE = 1024 * 1024  # [bytes] of uncompressed chunk data
DELIMITER = '=' * 80 + '\n'

#: Topics of the panto node set and their types (the recorder's defaults).
PANTO_TOPICS = {
    '/pantograph/state': 'panto_msgs/msg/PantographState',
    '/contact_force': 'panto_msgs/msg/ContactForce',
    '/catenary/support': 'panto_msgs/msg/CatenaryState',
    '/pantograph/command': 'panto_msgs/msg/ActuatorCommand',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
    '/pantograph/run_info': 'std_msgs/msg/String',
    '/clock': 'rosgraph_msgs/msg/Clock',
}
RUN_INFO_TOPIC = '/pantograph/run_info'
#: Stamps at or above this [ns] (about 11.6 days) are taken for wall-clock time, not
#: simulation time; such messages are logged at the latest simulation stamp instead.
WALL_CLOCK_STAMP_NS = 10 ** 15

#: rmw's "infinite" duration (RMW_DURATION_INFINITE) as rosbag2 writes it [s, ns].
INFINITE_DURATION = (9223372036, 854775807)
_INFINITE_NS = INFINITE_DURATION[0] * 1_000_000_000 + INFINITE_DURATION[1]

_PRIMITIVES = frozenset(('bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8',
                         'int16', 'uint16', 'int32', 'uint32', 'int64', 'uint64', 'string',
                         'wstring'))
# Field types of a .msg file ("foo_msgs/Bar" in "foo_msgs/Bar[] bar"): rosbag2's own regex.
_MSG_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
# Stamp at the start of a CDR message (after the 4-byte encapsulation header).
_STAMP_LE = struct.Struct('<iI')
_STAMP_BE = struct.Struct('>iI')


class RecordingError(RuntimeError):
    """A recording that cannot be written or recovered; the message says why."""


# ---------------------------------------------------------------------------- definitions
def split_type_name(type_name: str) -> tuple:
    """``pkg/msg/Type`` or ``pkg/Type`` -> (pkg, 'msg', Type)."""
    parts = type_name.split('/')
    if len(parts) == 2:
        return parts[0], 'msg', parts[1]
    if len(parts) == 3:
        return tuple(parts)
    raise RecordingError(f'message type {type_name!r} is not "pkg/msg/Type"')


def normalize_type_name(type_name: str) -> str:
    """The ``pkg/msg/Type`` spelling of a type name."""
    return '/'.join(split_type_name(type_name))


def _share_file(type_name: str, extension: str) -> str:
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

    package, namespace, name = split_type_name(type_name)
    try:
        share = get_package_share_directory(package)
    except PackageNotFoundError:
        raise RecordingError(f'package {package!r} of message type {type_name!r} is not '
                             f'installed (not in the ament index)') from None
    path = os.path.join(share, namespace, name + extension)
    if not os.path.isfile(path):
        raise RecordingError(f'no definition {path} for message type {type_name!r}')
    return path


def msg_dependencies(text: str, package: str) -> list:
    """Non-primitive field types of a .msg text, qualified with ``package``, sorted."""
    deps = set()
    for match in _MSG_FIELD_TYPE.finditer(text):
        name = match.group(1)
        if name in _PRIMITIVES:
            continue
        deps.add(name if '/' in name else f'{package}/{name}')
    return sorted(deps)


def message_definition(type_name: str, loader=None) -> str:
    """Full ``ros2msg`` definition text of a type, as rosbag2 writes it in the schema.

    Parameters
    ----------
    type_name : str
        ``pkg/msg/Type``.
    loader : callable, optional
        ``loader(type_name) -> str`` returning a ``.msg`` text; default reads the package's
        share directory through the ament index.
    """
    if loader is None:
        def loader(name):
            with open(_share_file(name, '.msg'), encoding='utf-8') as stream:
                return stream.read()
    seen = set()

    def append(name, depth):
        if depth <= 0:
            raise RecordingError(f'recursion too deep resolving the definition of {type_name}')
        text = loader(name)
        result = text
        for dep in msg_dependencies(text, split_type_name(name)[0]):
            key = normalize_type_name(dep)
            if key in seen:
                continue
            seen.add(key)
            result += '\n' + DELIMITER + f'MSG: {dep}\n' + append(dep, depth - 1)
        return result

    return append(type_name, 50)


def type_hash(type_name: str) -> str:
    """The ``RIHS01_...`` type description hash of a type ('' if it cannot be found)."""
    try:
        path = _share_file(type_name, '.json')
    except RecordingError:
        return ''
    with open(path, encoding='utf-8') as stream:
        description = json.load(stream)
    wanted = normalize_type_name(type_name)
    for entry in description.get('type_hashes', []):
        if entry.get('type_name') == wanted:
            return str(entry.get('hash_string', ''))
    return ''


# ---------------------------------------------------------------------------- QoS
def qos_dict(history='keep_last', depth=10, reliability='reliable', durability='volatile',
             deadline_ns=None, lifespan_ns=None, liveliness='automatic',
             liveliness_lease_duration_ns=None, avoid_ros_namespace_conventions=False) -> dict:
    """A QoS profile as rosbag2 stores it; durations [ns], None or 0 = infinite."""
    def duration(ns):
        ns = _INFINITE_NS if not ns or ns >= _INFINITE_NS else int(ns)
        return {'sec': ns // 1_000_000_000, 'nsec': ns % 1_000_000_000}

    return {'history': str(history).lower(), 'depth': int(depth),
            'reliability': str(reliability).lower(), 'durability': str(durability).lower(),
            'deadline': duration(deadline_ns), 'lifespan': duration(lifespan_ns),
            'liveliness': str(liveliness).lower(),
            'liveliness_lease_duration': duration(liveliness_lease_duration_ns),
            'avoid_ros_namespace_conventions': bool(avoid_ros_namespace_conventions)}


def qos_profiles_yaml(profiles) -> str:
    """``offered_qos_profiles`` text: the YAML sequence rosbag2 (yaml-cpp) writes."""
    lines = []
    for profile in profiles:
        first = True
        for key in ('history', 'depth', 'reliability', 'durability', 'deadline', 'lifespan',
                    'liveliness', 'liveliness_lease_duration',
                    'avoid_ros_namespace_conventions'):
            value = profile[key]
            prefix = '- ' if first else '  '
            first = False
            if isinstance(value, dict):
                lines.append(f'{prefix}{key}:')
                lines.append(f'    sec: {value["sec"]}')
                lines.append(f'    nsec: {value["nsec"]}')
            elif isinstance(value, bool):
                lines.append(f'{prefix}{key}: {"true" if value else "false"}')
            else:
                lines.append(f'{prefix}{key}: {value}')
    return '\n'.join(lines) if lines else '[]'


def parse_qos_profiles(text: str) -> list:
    """The profiles of an ``offered_qos_profiles`` text (list of dicts)."""
    import yaml

    if not text:
        return []
    value = yaml.safe_load(text)
    return list(value) if isinstance(value, list) else []


# ---------------------------------------------------------------------------- stamps
def cdr_stamp_ns(data) -> int | None:
    """Simulation stamp [ns] at the start of a CDR message, None if too short.

    Reads only the 8 bytes after the 4-byte encapsulation header: ``int32 sec`` and
    ``uint32 nanosec`` of a leading ``std_msgs/Header`` (its stamp) or
    ``builtin_interfaces/Time`` (e.g. ``rosgraph_msgs/Clock``).
    """
    if len(data) < 12:
        return None
    layout = _STAMP_BE if data[1] in (0, 2) else _STAMP_LE
    sec, nanosec = layout.unpack_from(data, 4)
    return sec * 1_000_000_000 + nanosec


def leading_stamp(definition: str) -> bool:
    """True if the first field of a definition text is a Header or a Time (has a stamp)."""
    for line in definition.splitlines():
        line = line.split('#', 1)[0].strip()
        if not line:
            continue
        field_type = line.split()[0]
        return field_type in ('std_msgs/Header', 'std_msgs/msg/Header', 'Header',
                              'builtin_interfaces/Time', 'builtin_interfaces/msg/Time')
    return False


def sha256_file(path: str) -> str:
    """Hex SHA-256 of a file."""
    digest = hashlib.sha256()
    with open(path, 'rb') as stream:
        for block in iter(lambda: stream.read(1 << 20), b''):
            digest.update(block)
    return digest.hexdigest()


# ---------------------------------------------------------------------------- writer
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
    """

    def __init__(self, path: str, chunk_size: int = DEFAULT_CHUNK_SIZE,
                 compression: str | None = None, library: str = 'panto_sim mcap_record'):
        from mcap.writer import CompressionType, Writer

        self.path = path
        directory = os.path.dirname(os.path.abspath(path))
        os.makedirs(directory, exist_ok=True)
        if compression is None:
            kind, self.compression = _compression()
        else:
            kinds = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4,
                     '': CompressionType.NONE, 'none': CompressionType.NONE}
            kind = kinds[compression]
            self.compression = '' if compression == 'none' else compression
        self._stream = open(path, 'wb')
        self._writer = Writer(self._stream, chunk_size=chunk_size, compression=kind)
        self._writer.start(profile=PROFILE, library=library)
        self._stream.flush()
        self._schemas = {}
        self.topics = {}
        self._by_channel = {}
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
        schema_id = self._schemas.get(type_name)
        if schema_id is None:
            text = message_definition(type_name) if definition is None else definition
            schema_id = self._writer.register_schema(type_name, SCHEMA_ENCODING,
                                                     text.encode('utf-8'))
            self._schemas[type_name] = schema_id
        digest = type_hash(type_name) if topic_type_hash is None else topic_type_hash
        profiles = list(qos_profiles)
        channel_id = self._writer.register_channel(
            name, MESSAGE_ENCODING, schema_id,
            {'offered_qos_profiles': qos_profiles_yaml(profiles), 'topic_type_hash': digest})
        topic = Topic(name, type_name, channel_id, profiles, digest)
        self.topics[name] = topic
        self._by_channel[channel_id] = topic
        return topic

    # -- hot path -------------------------------------------------------------------------
    def write(self, topic: Topic, data: bytes, log_time: int, sequence: int = 0,
              publish_time: int | None = None) -> None:
        """Append one serialized message; publish time defaults to ``log_time`` [ns]."""
        self._writer.add_message(topic.channel_id, log_time, data,
                                 log_time if publish_time is None else publish_time, sequence)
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
        self._writer.add_metadata(name, data)
        self._stream.flush()

    def add_attachment(self, name: str, data: bytes, media_type: str = 'text/csv',
                       log_time: int = 0, create_time: int | None = None) -> None:
        """Attach a file (e.g. the feedforward CSV)."""
        create_time = time.time_ns() if create_time is None else create_time
        self._writer.add_attachment(create_time, log_time, name, media_type, data)
        self._stream.flush()

    # -- durability -----------------------------------------------------------------------
    def flush(self) -> None:
        """Write the chunk in progress to the OS (survives a SIGKILL of this process)."""
        self._writer.flush()

    @property
    def message_count(self) -> int:
        return self._times.count

    @property
    def bytes_written(self) -> int:
        return self._stream.tell()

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
        import yaml

        self._writer.flush()
        text = yaml.safe_dump(self.bag_metadata(), sort_keys=False, default_flow_style=False)
        self._writer.add_metadata(ROSBAG2_METADATA, {'serialized_metadata': text})
        self._writer.finish()
        self._stream.close()
        self.closed = True

    def abort(self) -> None:
        """Close the file without summary (it stays recoverable)."""
        if not self.closed:
            self._stream.close()
            self.closed = True

    def counts(self) -> dict:
        """Messages written per topic."""
        return {name: t.count for name, t in self.topics.items()}


# ---------------------------------------------------------------------------- recovery
@dataclass
class RecoveryReport:
    """What :func:`recover` found: messages per topic and why it stopped reading."""

    messages: int
    per_topic: dict
    metadata: list
    attachments: list
    stop_reason: str
    complete: bool


def recover(source: str, destination: str) -> RecoveryReport:
    """Copy the readable part of a (truncated) MCAP file into a complete, summarized one.

    Reads records in file order with the mcap library's non-strict stream reader until the
    end of the file or the first record it cannot read (the truncation point of a killed
    recorder), then writes every schema, channel, message, metadata record and attachment
    found to ``destination`` with a fresh summary and ``rosbag2`` metadata record.
    """
    from mcap.exceptions import McapError
    from mcap.records import Attachment, Channel, DataEnd, Footer, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader

    if os.path.abspath(source) == os.path.abspath(destination):
        raise RecordingError('the recovered file must not overwrite its source')
    with open(source, 'rb') as stream:
        if stream.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise RecordingError(f'{source}: not an MCAP file (no MCAP magic)')
    writer = None
    schemas, channels, out_topics = {}, {}, {}
    metadata_names, attachment_names = [], []
    stop_reason = 'end of file'
    complete = False
    source_rosbag2 = None
    try:
        with open(source, 'rb') as stream:
            reader = StreamReader(stream, skip_magic=False)
            writer = Rosbag2McapWriter(destination, library='panto_sim recover')
            try:
                for record in reader.records:
                    if isinstance(record, Schema):
                        schemas[record.id] = record
                    elif isinstance(record, Channel):
                        channels[record.id] = record
                    elif isinstance(record, Message):
                        channel = channels.get(record.channel_id)
                        if channel is None:
                            continue
                        topic = out_topics.get(channel.id)
                        if topic is None:
                            schema = schemas.get(channel.schema_id)
                            if schema is None:
                                continue
                            topic = writer.add_topic(
                                channel.topic, schema.name,
                                parse_qos_profiles(channel.metadata.get(
                                    'offered_qos_profiles', '')),
                                definition=schema.data.decode('utf-8'),
                                topic_type_hash=channel.metadata.get('topic_type_hash', ''))
                            out_topics[channel.id] = topic
                        writer.write(topic, record.data, record.log_time, record.sequence,
                                     record.publish_time)
                    elif isinstance(record, Metadata):
                        if record.name == ROSBAG2_METADATA:
                            source_rosbag2 = record.metadata
                            continue
                        writer.add_run_metadata(dict(record.metadata), name=record.name)
                        metadata_names.append(record.name)
                    elif isinstance(record, Attachment):
                        writer.add_attachment(record.name, record.data, record.media_type,
                                              record.log_time, record.create_time)
                        attachment_names.append(record.name)
                    elif isinstance(record, (DataEnd, Footer)):
                        complete = True
                        stop_reason = 'the file is complete (it had its summary)'
                        break
            except (McapError, EOFError, ValueError, struct.error, OSError) as exc:
                stop_reason = f'truncated: {type(exc).__name__}: {exc}'.rstrip(': ')
            except Exception as exc:  # noqa: BLE001 - e.g. zstd errors on a cut chunk
                stop_reason = f'unreadable data: {type(exc).__name__}: {exc}'
            # Channels without any recovered message keep their place in the file.
            for channel in channels.values():
                schema = schemas.get(channel.schema_id)
                if channel.id not in out_topics and schema is not None:
                    writer.add_topic(channel.topic, schema.name,
                                     parse_qos_profiles(channel.metadata.get(
                                         'offered_qos_profiles', '')),
                                     definition=schema.data.decode('utf-8'),
                                     topic_type_hash=channel.metadata.get(
                                         'topic_type_hash', ''))
            if source_rosbag2 is not None:
                writer.custom_data['recovered_from_complete_file'] = 'true'
            writer.custom_data['recovered_from'] = os.path.basename(source)
            writer.close()
    except BaseException:
        if writer is not None and not writer.closed:
            writer.abort()
        raise
    return RecoveryReport(messages=writer.message_count, per_topic=writer.counts(),
                          metadata=metadata_names, attachments=attachment_names,
                          stop_reason=stop_reason, complete=complete)

