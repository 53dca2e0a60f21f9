"""
Writing MCAP files the way rosbag2's MCAP storage plugin does.

Profile 'ros2'; one schema per message type, encoding 'ros2msg', whose data is the type's
.msg text followed by every type it depends on, each after a line of 80 '=' and a
'MSG: pkg/Type' line (what rosbag2 and mcap_ros2 write and read); 'cdr' message payloads
exactly as rclpy serializes them; zstd-compressed chunks with message indexes and a summary
section, so readers can seek.  ``ChunkWriter`` lays the file out as mcap's own ``Writer``
does (the same records, from ``mcap.records``), but packs each Message record with one
``struct`` call into the open chunk: at 10 kHz mcap's per-message record objects were the
recorder's largest cost.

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

import collections
import errno
import functools
import json
import os
import re
import struct
import sys
import zlib

import lz4.frame
import zstandard
from ament_index_python.packages import get_package_share_directory
from mcap import records as R
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.writer import MCAP0_MAGIC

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


_MESSAGE = struct.Struct('<BQHIQQ')     # opcode, length, channel, sequence, log, publish
_CHUNK_HEAD = struct.Struct('<BQQQQII')  # opcode, length, start, end, size, crc, len(comp)
_U64 = struct.Struct('<Q')
_OP_MESSAGE, _OP_MESSAGE_INDEX = int(Opcode.MESSAGE), int(Opcode.MESSAGE_INDEX)


@functools.lru_cache(maxsize=None)
def _index_struct(k: int) -> struct.Struct:
    """Return the struct of a MessageIndex record of k/2 (log time, offset) pairs."""
    return struct.Struct(f'<BQHI{k}Q')


class ChunkWriter:
    """
    MCAP writer: chunked, indexed, with statistics and summary offsets (as mcap's Writer).

    ``add_message`` appends one packed Message record to the open chunk; ``flush`` closes
    the chunk (compressed, with its message indexes) and hands the file to the OS.  Schemas
    and channels go into the open chunk and are repeated in the summary, as mcap writes.
    """

    def __init__(self, stream, chunk_size: int, compression: str):
        self._stream = stream
        self._chunk_size = chunk_size
        self._compression = compression        # 'lz4' | 'zstd'
        self._schemas: dict[int, R.Schema] = {}
        self._channels: dict[int, R.Channel] = {}
        self._chunk_indexes: list[R.ChunkIndex] = []
        self._metadata_indexes: list[R.MetadataIndex] = []
        self._counts = collections.Counter()     # channel id -> messages
        self._message_start = self._message_end = 0
        self._metadata_count = 0
        self._new_chunk()

    def _new_chunk(self) -> None:
        self._parts: list[bytes] = []
        self._size = 0
        self._index: dict[int, list] = {}        # channel id -> [(log time, offset)]
        self._start = self._end = None

    def _records(self, *records) -> bytes:
        b = RecordBuilder()
        for r in records:
            r.write(b)
        return b.end()

    def start(self, profile: str, library: str) -> None:
        self._stream.write(MCAP0_MAGIC + self._records(R.Header(profile=profile,
                                                                library=library)))

    def _to_chunk(self, data: bytes) -> None:
        self._parts.append(data)
        self._size += len(data)

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        sid = len(self._schemas) + 1
        self._schemas[sid] = R.Schema(id=sid, name=name, encoding=encoding, data=data)
        self._to_chunk(self._records(self._schemas[sid]))
        return sid

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: dict) -> int:
        cid = len(self._channels) + 1
        self._channels[cid] = R.Channel(id=cid, topic=topic, message_encoding=message_encoding,
                                        schema_id=schema_id, metadata=metadata)
        self._to_chunk(self._records(self._channels[cid]))
        return cid

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int,
                    sequence: int) -> None:
        size = self._size
        index = self._index.get(channel_id)
        if index is None:      # (log time, offset) pairs, flat: packed as they are
            self._index[channel_id] = [log_time, size]
        else:
            index += (log_time, size)
        n = len(data)
        self._parts += (_MESSAGE.pack(_OP_MESSAGE, 22 + n, channel_id, sequence, log_time,
                                      publish_time), data)
        self._size = size = size + _MESSAGE.size + n
        if self._start is None:
            self._start = self._end = log_time
        elif log_time < self._start:
            self._start = log_time
        elif log_time > self._end:
            self._end = log_time
        self._counts[channel_id] += 1
        if size > self._chunk_size:
            self._finish_chunk()

    def _finish_chunk(self) -> None:
        if not self._index:       # no message yet (schemas and channels wait for one)
            return
        data = b''.join(self._parts)
        packed = (lz4.frame.compress(data) if self._compression == 'lz4'
                  else zstandard.compress(data))
        if not self._chunk_indexes:
            self._message_start, self._message_end = self._start, self._end
        else:
            self._message_start = min(self._message_start, self._start)
            self._message_end = max(self._message_end, self._end)
        # Chunk and MessageIndex records packed here (mcap.records' layout): a 1 ms chunk
        # holds ~10 messages, and building their records as objects cost as much again
        comp = self._compression.encode()
        chunk_bytes = _CHUNK_HEAD.pack(
            Opcode.CHUNK, 8 + 8 + 8 + 4 + 4 + len(comp) + 8 + len(packed), self._start,
            self._end, len(data), zlib.crc32(data), len(comp)) + comp + _U64.pack(
            len(packed)) + packed
        offset = self._stream.tell()
        index_start = offset + len(chunk_bytes)
        offsets, parts, pos = {}, [], index_start
        for cid, flat in self._index.items():
            k = len(flat)
            rec = _index_struct(k).pack(_OP_MESSAGE_INDEX, 6 + 8 * k, cid, 8 * k, *flat)
            offsets[cid] = pos
            pos += len(rec)
            parts.append(rec)
        self._stream.write(chunk_bytes + b''.join(parts))
        self._chunk_indexes.append(R.ChunkIndex(
            message_start_time=self._start, message_end_time=self._end,
            chunk_start_offset=offset, chunk_length=len(chunk_bytes),
            message_index_offsets=offsets, message_index_length=pos - index_start,
            compression=self._compression, compressed_size=len(packed),
            uncompressed_size=len(data)))
        self._new_chunk()

    def flush(self) -> None:
        """Close the open chunk (if it holds a message) and flush the file to the OS."""
        self._finish_chunk()
        self._stream.flush()

    def add_metadata(self, name: str, data: dict) -> None:
        offset = self._stream.tell()
        rec = self._records(R.Metadata(name=name, metadata=data))
        self._stream.write(rec)
        self._metadata_indexes.append(R.MetadataIndex(offset=offset, length=len(rec),
                                                      name=name))
        self._metadata_count += 1

    def finish(self) -> None:
        """Close the chunk, write DataEnd, the summary, its offsets, the footer and magic."""
        self._finish_chunk()
        self._stream.write(self._records(R.DataEnd(data_section_crc=0)))
        summary_start = self._stream.tell()
        stats = R.Statistics(
            message_count=sum(self._counts.values()), schema_count=len(self._schemas),
            channel_count=len(self._channels), attachment_count=0,
            metadata_count=self._metadata_count, chunk_count=len(self._chunk_indexes),
            message_start_time=self._message_start, message_end_time=self._message_end,
            channel_message_counts=dict(self._counts))
        groups = ((Opcode.SCHEMA, list(self._schemas.values())),
                  (Opcode.CHANNEL, list(self._channels.values())),
                  (Opcode.STATISTICS, [stats]), (Opcode.CHUNK_INDEX, self._chunk_indexes),
                  (Opcode.ATTACHMENT_INDEX, []),
                  (Opcode.METADATA_INDEX, self._metadata_indexes))
        summary, offsets = b'', []
        for opcode, records in groups:
            data = self._records(*records)
            offsets.append(R.SummaryOffset(group_opcode=opcode,
                                           group_start=summary_start + len(summary),
                                           group_length=len(data)))
            summary += data
        offset_start = summary_start + len(summary)
        summary += self._records(*offsets)
        crc = zlib.crc32(summary)
        crc = zlib.crc32(struct.pack('<BQQQ', Opcode.FOOTER, 20, summary_start, offset_start),
                         crc)
        self._stream.write(summary + self._records(R.Footer(
            summary_start=summary_start, summary_offset_start=offset_start,
            summary_crc=crc)) + MCAP0_MAGIC)


class McapBagWriter:
    """An MCAP file as rosbag2 writes it: register topics, add serialized messages, finish."""

    def __init__(self, path: str, chunk_size: int = 1 << 16, overwrite: bool = False,
                 chunk_span_ns: int | None = 1_000_000, library: str = 'recorder'):
        self.path = path
        self._file = open_exclusive(path, overwrite)
        self._span_ns = chunk_span_ns
        self._chunk_start_ns = None        # log time of the open chunk's first message
        self._writer = ChunkWriter(self._file, chunk_size,
                                   'zstd' if chunk_span_ns is None else 'lz4')
        self._writer.start(profile='ros2', library=f'jaw_sim_pkg {library} (rosbag2 MCAP layout)')
        self._schemas: dict[str, int] = {}
        self.channels: dict[str, int] = {}
        self.counts: dict[str, int] = {}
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
        return cid

    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int) -> None:
        """Add one serialized message; close the chunk by time span and at every event."""
        if self._span_ns is not None:
            if self._chunk_start_ns is None:
                self._chunk_start_ns = log_time_ns
            elif log_time_ns - self._chunk_start_ns >= self._span_ns:
                self.flush()
                self._chunk_start_ns = log_time_ns
        seq = self.counts[topic]        # the topic's sequence number is its count so far
        self._writer.add_message(self.channels[topic], log_time_ns, data, publish_time_ns, seq)
        self.counts[topic] = seq + 1
        if topic in FLUSH_TOPICS and self._span_ns is not None:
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
