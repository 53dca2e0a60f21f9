"""
Writing MCAP files the way rosbag2's MCAP storage plugin does.

Profile 'ros2'; one schema per message type, encoding 'ros2msg', whose data is the type's
.msg text followed by every type it depends on, each after a line of 80 '=' and a
'MSG: pkg/Type' line (what rosbag2 and mcap_ros2 write and read); 'cdr' message payloads
exactly as rclpy serializes them; zstd-compressed chunks with message indexes and a summary
section, so readers can seek.
"""

from __future__ import annotations

import os
import re
import sys

from ament_index_python.packages import get_package_share_directory
from mcap.writer import CompressionType, IndexType, Writer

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
    import json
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


class McapBagWriter:
    """An MCAP file as rosbag2 writes it: register topics, add serialized messages, finish."""

    def __init__(self, path: str, chunk_size: int = 1 << 16):
        # 64 KiB chunks: a recorder killed mid-trial still leaves most of the trial readable
        directory = os.path.dirname(path)
        if directory:
            os.makedirs(directory, exist_ok=True)
        self.path = path
        self._file = open(path, 'wb')
        self._writer = Writer(self._file, chunk_size=chunk_size,
                              compression=CompressionType.ZSTD, index_types=IndexType.ALL,
                              use_chunking=True, use_statistics=True, use_summary_offsets=True)
        self._writer.start(profile='ros2', library='jaw_sim_pkg recorder (rosbag2 MCAP layout)')
        self._schemas: dict[str, int] = {}
        self.channels: dict[str, int] = {}
        self.counts: dict[str, int] = {}
        self._sequence: dict[str, int] = {}
        self.closed = False

    def add_topic(self, topic: str, full_type: str, latched: bool = False) -> int:
        if topic in self.channels:
            return self.channels[topic]
        if full_type not in self._schemas:
            self._schemas[full_type] = self._writer.register_schema(
                name=full_type, encoding='ros2msg',
                data=message_definition(full_type).encode('utf-8'))
        qos = _QOS_YAML.format(history='keep_last' if latched else 'keep_all',
                               depth=1 if latched else 0,
                               durability='transient_local' if latched else 'volatile')
        metadata = {'offered_qos_profiles': qos}
        h = type_hash(full_type)
        if h:
            metadata['topic_type_hash'] = h
        cid = self._writer.register_channel(topic=topic, message_encoding='cdr',
                                            schema_id=self._schemas[full_type],
                                            metadata=metadata)
        self.channels[topic] = cid
        self.counts[topic] = 0
        self._sequence[topic] = 0
        return cid

    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int) -> None:
        seq = self._sequence[topic]
        self._writer.add_message(self.channels[topic], log_time=log_time_ns, data=data,
                                 publish_time=publish_time_ns, sequence=seq)
        self._sequence[topic] = seq + 1
        self.counts[topic] += 1

    def add_metadata(self, name: str, data: dict) -> None:
        self._writer.add_metadata(name, {str(k): str(v) for k, v in data.items()})

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        self._writer.finish()
        self._file.close()
