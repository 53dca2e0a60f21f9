"""
Writing MCAP files the way rosbag2's MCAP storage plugin does.

Profile 'ros2'; one schema per message type, encoding 'ros2msg', whose data is the type's
.msg text followed by every type it depends on, each after a line of 80 '=' and a
'MSG: pkg/Type' line (what rosbag2 and mcap_ros2 write and read); 'cdr' message payloads
exactly as rclpy serializes them; zstd-compressed chunks with message indexes and a summary
section, so readers can seek.

Crash safety: a chunk is closed and the file flushed to the operating system whenever the
open chunk spans ``chunk_span_ns`` of message time (1 ms) and after every message on a
``format.FLUSH_TOPICS`` topic (events, trial conditions), so a writer killed at any moment
leaves at most that span of messages unwritten and never an event; ``recording.recover``
turns such a file into a complete bag.  Those small chunks are lz4-compressed (zstd, which
packs large chunks better, costs twice the time on 1 ms chunks); files written in one go
(offline, synth, recover) keep zstd.  rosbag2 and the mcap readers take either.  The file
is created exclusively: an existing file is refused unless ``overwrite``.
"""

from __future__ import annotations

import errno
import json
import os
import re
import sys

from ament_index_python.packages import get_package_share_directory
from mcap.writer import CompressionType, IndexType, Writer

from .format import FLUSH_TOPICS

SEPARATOR = '=' * 80
_PRIMITIVES = {
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16', 'int32',
    'uint32', 'int64', 'uint64', 'string', 'wstring',
}
_FIELD = re.compile(r'^\s*([A-Za-z][\w/]*)(\[[^\]]*\])?\s+([A-Za-z]\w*)\s*(.*)$')

# rosbag2 stores the offering publishers' QoS per channel; every rig topic is published
# reliable / volatile / keep-all (the trial condition: transient-local, keep-last 1)
_QOS_YAML = ('- history: {history}\n  depth: {depth}\n  reliability: reliable\n'
             '  durability: {durability}\n  deadline:\n    sec: 9223372036\n'
             '    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n'
             '  liveliness: automatic\n  liveliness_lease_duration:\n    sec: 9223372036\n'
             '    nsec: 854775807\n  avoid_ros_namespace_conventions: false\n')


def type_name(msg_type) -> str:
    """'pkg/msg/Type' of a generated message class."""
    module = msg_type.__module__.split('.')
    return f'{module[0]}/{module[1]}/{msg_type.__name__}'


def share_directory(pkg: str) -> str:
    """
    share/<pkg> of an interface package: the ament index, else the Python prefix.

    The ROS wheels install share/<pkg> into the virtualenv without registering it in the
    ament index that the workspace's setup script points to.
    """
    try:
        return get_package_share_directory(pkg)
    except (LookupError, ValueError):
        pass
    for prefix in [sys.prefix] + os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        candidate = os.path.join(prefix, 'share', pkg)
        if prefix and os.path.isdir(candidate):
            return candidate
    raise LookupError(f'no share/{pkg} directory (ament index or {sys.prefix}/share)')


def _msg_text(pkg: str, name: str) -> str:
    path = os.path.join(share_directory(pkg), 'msg', f'{name}.msg')
    with open(path, encoding='utf-8') as f:
        return f.read()


def _dependencies(pkg: str, text: str) -> list[str]:
    deps = []
    for line in text.splitlines():
        line = line.split('#', 1)[0].strip()
        if not line:
            continue
        m = _FIELD.match(line)
        if m is None:
            continue
        ftype, rest = m.group(1), m.group(4)
        if rest.startswith('='):      # a constant
            continue
        ftype = ftype.split('<=')[0]
        if ftype in _PRIMITIVES:
            continue
        if '/' not in ftype:
            ftype = f'{pkg}/{ftype}'
        parts = ftype.split('/')
        deps.append(f'{parts[0]}/{parts[-1]}')
    return deps


def message_definition(full_type: str) -> str:
    """Return the ros2msg schema of 'pkg/msg/Type' with its dependencies, rosbag2-style."""
    pkg, _, name = full_type.split('/')
    root = _msg_text(pkg, name)
    out = [root if root.endswith('\n') else root + '\n']
    seen = {f'{pkg}/{name}'}
    queue = _dependencies(pkg, root)
    while queue:
        dep = queue.pop(0)
        if dep in seen:
            continue
        seen.add(dep)
        dpkg, dname = dep.split('/')
        text = _msg_text(dpkg, dname)
        if not text.endswith('\n'):
            text += '\n'
        out.append(f'{SEPARATOR}\nMSG: {dep}\n{text}')
        queue.extend(_dependencies(dpkg, text))
    return ''.join(out)


def type_hash(full_type: str) -> str:
    """Return the RIHS01 type hash rosidl stored with the type ('' if not found)."""
    pkg, _, name = full_type.split('/')
    try:
        path = os.path.join(share_directory(pkg), 'msg', f'{name}.json')
        with open(path, encoding='utf-8') as f:
            hashes = json.load(f).get('type_hashes', [])
    except (OSError, ValueError, LookupError):
        return ''
    for h in hashes:
        if h.get('type_name') == full_type:
            return h.get('hash_string', '')
    return ''


class RecordingError(ValueError):
    """A bag that cannot be written where asked; the message is one sentence."""


def open_exclusive(path: str, overwrite: bool = False):
    """
    Open ``path`` for a new bag (binary); raise RecordingError with one sentence if it can't be.

    Creates the missing folders.  Refuses an existing file unless ``overwrite``, a folder,
    and a place the user may not write.
    """
    if os.path.isdir(path):
        raise RecordingError(f'bag_path {path} is a folder; give a file name such as '
                             f'{os.path.join(path, "trial.mcap")}')
    directory = os.path.dirname(path)
    try:
        if directory:
            os.makedirs(directory, exist_ok=True)
        return open(path, 'wb' if overwrite else 'xb')
    except FileExistsError:
        raise RecordingError(f'bag_path {path} exists; give another path, or overwrite:=true '
                             'to replace it') from None
    except OSError as error:
        why = error.strerror or str(error)
        if error.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
            why = f'{why}: choose a folder you may write to'
        raise RecordingError(f'bag_path {path} cannot be written ({why})') from None


class McapBagWriter:
    """An MCAP file as rosbag2 writes it: register topics, add serialized messages, finish."""

    def __init__(self, path: str, chunk_size: int = 1 << 16, overwrite: bool = False,
                 chunk_span_ns: int | None = 1_000_000, library: str = 'recorder'):
        self.path = path
        self._file = open_exclusive(path, overwrite)
        self._span_ns = chunk_span_ns
        self._chunk_start_ns = None        # log time of the open chunk's first message
        self._writer = Writer(self._file, chunk_size=chunk_size,
                              compression=(CompressionType.ZSTD if chunk_span_ns is None
                                           else CompressionType.LZ4),
                              index_types=IndexType.ALL,
                              use_chunking=True, use_statistics=True, use_summary_offsets=True)
        self._writer.start(profile='ros2', library=f'jaw_sim_pkg {library} (rosbag2 MCAP layout)')
        self._schemas: dict[str, int] = {}
        self.channels: dict[str, int] = {}
        self.counts: dict[str, int] = {}
        self._sequence: dict[str, int] = {}
        self.closed = False

    def add_topic(self, topic: str, full_type: str, latched: bool = False,
                  schema: tuple | None = None, metadata: dict | None = None) -> int:
        """
        Register a topic (once); return its channel id.

        ``schema`` (encoding, data) and ``metadata`` copy another bag's channel (recovery);
        by default the schema is the installed .msg text and the QoS that of the rig.
        """
        if topic in self.channels:
            return self.channels[topic]
        if full_type not in self._schemas:
            encoding, data = schema or ('ros2msg', message_definition(full_type).encode())
            self._schemas[full_type] = self._writer.register_schema(
                name=full_type, encoding=encoding, data=data)
        if metadata is None:
            qos = _QOS_YAML.format(history='keep_last' if latched else 'keep_all',
                                   depth=1 if latched else 0,
                                   durability='transient_local' if latched else 'volatile')
            metadata = {'offered_qos_profiles': qos}
            h = type_hash(full_type)
            if h:
                metadata['topic_type_hash'] = h
        cid = self._writer.register_channel(topic=topic, message_encoding='cdr',
                                            schema_id=self._schemas[full_type],
                                            metadata=dict(metadata))
        self.channels[topic] = cid
        self.counts[topic] = 0
        self._sequence[topic] = 0
        return cid

    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int) -> None:
        """Add one serialized message; close the chunk by time span and at every event."""
        if self._span_ns is not None:
            if self._chunk_start_ns is None:
                self._chunk_start_ns = log_time_ns
            elif log_time_ns - self._chunk_start_ns >= self._span_ns:
                self.flush()
                self._chunk_start_ns = log_time_ns
        seq = self._sequence[topic]
        self._writer.add_message(self.channels[topic], log_time=log_time_ns, data=data,
                                 publish_time=publish_time_ns, sequence=seq)
        self._sequence[topic] = seq + 1
        self.counts[topic] += 1
        if self._span_ns is not None and topic in FLUSH_TOPICS:
            self.flush()

    def flush(self) -> None:
        """Close the open chunk and hand everything written to the operating system."""
        self._writer.flush()
        self._chunk_start_ns = None

    def add_metadata(self, name: str, data: dict) -> None:
        """Add a metadata record (values as strings), flushed at once."""
        self._writer.add_metadata(name, {str(k): str(v) for k, v in data.items()})
        if self._span_ns is not None:
            self._file.flush()

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        self._writer.finish()
        self._file.close()
