"""
Read rig bags (MCAP, rosbag2 layout) into trials aligned to the release, without ROS.

Messages are decoded from the schemas stored in the bag (mcap-ros2-support), so any Python
with the ``mcap`` packages reads them.  A bag may hold several trials: each starts at a
RELEASED event and takes the condition last published on /rig/trial_condition (or, without
one, the bag's ``jaw_rig`` metadata).

The file is walked record by record (``scan``) rather than through the summary section, so
that a bag whose recorder was killed still gives every message of its complete chunks, and
a damaged bag is told apart from a cut one: a cut bag gives a ``TruncatedBagWarning`` that
says what was lost, a damaged, empty or foreign file a ``BagError`` that names the file and
what is wrong.
"""

from __future__ import annotations

import dataclasses
import io
import pathlib
import struct
import warnings
import zlib

import numpy as np

from ..model import Condition

TOPIC_FORCE = '/sensors/strain_gauge'
TOPIC_POSITION = '/sensors/lower_bar_position'
TOPIC_EVENTS = '/rig/events'
TOPIC_CONDITION = '/rig/trial_condition'
TOPIC_RESISTANCE = '/device/resistance'
TOPIC_JAW_STATE = '/jaw/state'
NEEDED = (TOPIC_FORCE, TOPIC_POSITION, TOPIC_EVENTS)
LOADING, ARMED, RELEASED, IMPACT, TRIAL_DONE = 0, 1, 2, 3, 4
EVENT_NAMES = ('LOADING', 'ARMED', 'RELEASED', 'IMPACT', 'TRIAL_DONE')

MAGIC = b'\x89MCAP0\r\n'
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE = 0x01, 0x02, 0x03, 0x04, 0x05
_OP_CHUNK, _OP_METADATA, _OP_DATA_END, _OP_STATISTICS = 0x06, 0x0C, 0x0F, 0x0B
_RECORD_NAMES = {0x01: 'Header', 0x02: 'Footer', 0x03: 'Schema', 0x04: 'Channel',
                 0x05: 'Message', 0x06: 'Chunk', 0x07: 'MessageIndex', 0x08: 'ChunkIndex',
                 0x09: 'Attachment', 0x0A: 'AttachmentIndex', 0x0B: 'Statistics',
                 0x0C: 'Metadata', 0x0D: 'MetadataIndex', 0x0E: 'SummaryOffset',
                 0x0F: 'DataEnd'}
_U64 = struct.Struct('<Q')
_CHUNK_TIMES = struct.Struct('<QQQ')   # message_start_time, message_end_time, uncompressed


class BagError(ValueError):
    """A bag that cannot be used: the message names the file and what is wrong."""


class TruncatedBagWarning(UserWarning):
    """A bag that ends early (recorder killed): its complete messages are read, the rest lost."""


@dataclasses.dataclass(frozen=True)
class ChannelInfo:
    """One topic of a bag: its name, message type and the recorder's channel metadata."""

    id: int
    topic: str
    type: str                 # schema name, e.g. 'jaw_interfaces/msg/StrainGaugeForce'
    message_encoding: str
    schema_encoding: str
    schema_data: bytes
    metadata: dict


@dataclasses.dataclass(frozen=True)
class RawMessage:
    """One recorded message, still serialized (CDR) as it went over the wire."""

    topic: str
    log_time_ns: int
    publish_time_ns: int
    sequence: int
    data: bytes


@dataclasses.dataclass
class Scan:
    """Everything in one bag file, in file order, nothing decoded yet."""

    path: pathlib.Path
    channels: dict            # topic -> ChannelInfo
    messages: list            # RawMessage in file (= recording) order
    metadata: dict            # name -> {key: value}
    truncated: bool = False
    lost: str = ''            # what a truncation lost, in words ('' when nothing)

    def counts(self) -> dict:
        """Messages per topic (topics without messages included, with 0)."""
        out = {t: 0 for t in self.channels}
        for m in self.messages:
            out[m.topic] += 1
        return out


def bag_files(path) -> list[pathlib.Path]:
    """One bag, or every *.mcap in a folder (sorted)."""
    p = pathlib.Path(path)
    if p.is_dir():
        files = sorted(p.glob('*.mcap'))
        if not files:
            raise BagError(f'{p}: folder holds no .mcap bag')
        return files
    if not p.exists():
        raise BagError(f'{p}: no such bag or folder')
    return [p]


def _stamp_s(msg) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def _record(cls, body: bytes, *args):
    from mcap.data_stream import ReadDataStream
    return cls.read(ReadDataStream(io.BytesIO(body)), *args)


class _Damaged(Exception):
    """Raised inside the walk for a record that is complete but does not parse."""


def scan(path) -> Scan:
    """
    Walk one bag record by record: channels, raw messages, metadata, truncation.

    Raises BagError for an empty, foreign or damaged file and for a bag without messages;
    warns (TruncatedBagWarning) when the file ends early, after reading every complete
    message before the cut.
    """
    from mcap import records as R
    path = pathlib.Path(path)
    if path.is_dir():
        raise BagError(f'{path}: is a folder; give one .mcap file')
    try:
        data = path.read_bytes()
    except OSError as error:
        raise BagError(f'{path}: cannot be read ({error.strerror or error})') from None
    size = len(data)
    if size == 0:
        raise BagError(f'{path}: empty file (0 bytes), not an MCAP bag')
    if data[:min(size, 8)] != MAGIC[:min(size, 8)]:
        raise BagError(f'{path}: not an MCAP file (bad magic bytes)')
    if size < 8:
        raise BagError(f'{path}: truncated inside the MCAP magic ({size} bytes): no message '
                       'was written')
    ends_with_footer = size >= 16 and data[-8:] == MAGIC
    schemas: dict[int, object] = {}
    by_id: dict[int, ChannelInfo] = {}
    out = Scan(path, {}, [], {})
    stats_count = None
    partial = None                       # (record name, pos, declared length, chunk span)
    footer = False
    data_end = False
    pos = 8

    def add_schema(s):
        schemas[s.id] = s

    def add_channel(c):
        s = schemas.get(c.schema_id)
        if c.schema_id != 0 and s is None:
            raise _Damaged(f'channel {c.topic} refers to schema {c.schema_id}, which the bag '
                           'does not hold')
        info = ChannelInfo(c.id, c.topic, s.name if s else '', c.message_encoding,
                           s.encoding if s else '', bytes(s.data) if s else b'',
                           dict(c.metadata))
        by_id[c.id] = info
        out.channels.setdefault(c.topic, info)

    def add_message(m):
        info = by_id.get(m.channel_id)
        if info is None:
            raise _Damaged(f'a message refers to channel {m.channel_id}, which the bag does '
                           'not hold')
        out.messages.append(RawMessage(info.topic, m.log_time, m.publish_time, m.sequence,
                                       bytes(m.data)))

    try:
        while pos < size and not footer:
            if pos + 9 > size:
                partial = ('record header', pos, None, None)
                break
            opcode = data[pos]
            (length,) = _U64.unpack_from(data, pos + 1)
            end = pos + 9 + length
            name = _RECORD_NAMES.get(opcode, f'opcode 0x{opcode:02x}')
            if opcode == 0:
                raise _Damaged(f'invalid record opcode 0x00 at byte {pos}')
            if end > size:
                if ends_with_footer:
                    # the file was finished (footer and magic at its end): a length that
                    # runs past the end is damage, not a cut
                    raise _Damaged(f'{name} record at byte {pos} claims {length} bytes, '
                                   f'beyond the end of the file ({size} bytes)')
                span = None
                if opcode == _OP_CHUNK and size - pos - 9 >= _CHUNK_TIMES.size:
                    span = _CHUNK_TIMES.unpack_from(data, pos + 9)[:2]
                partial = (name, pos, length, span)
                break
            body = data[pos + 9:end]
            try:
                if opcode == _OP_SCHEMA:
                    add_schema(_record(R.Schema, body))
                elif opcode == _OP_CHANNEL:
                    add_channel(_record(R.Channel, body))
                elif opcode == _OP_MESSAGE:
                    add_message(_record(R.Message, body, length))
                elif opcode == _OP_CHUNK:
                    for rec in _chunk_records(_record(R.Chunk, body)):
                        if isinstance(rec, R.Schema):
                            add_schema(rec)
                        elif isinstance(rec, R.Channel):
                            add_channel(rec)
                        elif isinstance(rec, R.Message):
                            add_message(rec)
                elif opcode == _OP_METADATA:
                    md = _record(R.Metadata, body)
                    out.metadata[md.name] = dict(md.metadata)
                elif opcode == _OP_DATA_END:
                    crc = _record(R.DataEnd, body).data_section_crc
                    if crc and zlib.crc32(data[:pos]) != crc:
                        raise _Damaged('the data section fails its CRC check')
                    data_end = True
                elif opcode == _OP_STATISTICS:
                    stats_count = _record(R.Statistics, body).message_count
                elif opcode == _OP_FOOTER:
                    footer = True
            except _Damaged:
                raise
            except Exception as error:  # noqa: BLE001  any parse failure of a whole record
                raise _Damaged(f'{name} record at byte {pos} is damaged ({_why(error)})') from None
            pos = end
    except _Damaged as damage:
        raise BagError(f'{path}: corrupt bag: {damage}') from None
    if footer and data[pos:pos + 8] != MAGIC and pos < size:
        raise BagError(f'{path}: corrupt bag: no MCAP magic after the footer')
    if stats_count is not None and stats_count != len(out.messages):
        raise BagError(f'{path}: corrupt bag: its statistics count {stats_count} messages, '
                       f'the chunks hold {len(out.messages)}')
    if not footer:
        out.truncated = True
        out.lost = _lost_text(out, size, pos, partial, data_end)
    if not out.messages:
        if out.truncated:
            raise BagError(f'{path}: truncated bag ({size} bytes) with no complete message: '
                           f'{out.lost}')
        raise BagError(f'{path}: the bag holds no messages (an empty recording)')
    if out.truncated:
        warnings.warn(f'{path}: truncated bag (recorder killed?): read {len(out.messages)} '
                      f'complete messages; lost: {out.lost}', TruncatedBagWarning, stacklevel=2)
    return out


def _why(error) -> str:
    text = str(error) or type(error).__name__
    return text if len(text) < 120 else text[:117] + '...'


def _chunk_records(chunk):
    from mcap.stream_reader import breakup_chunk
    if chunk.compression not in ('', 'zstd', 'lz4'):
        raise _Damaged(f'chunk compression {chunk.compression!r} is unknown')
    try:
        return breakup_chunk(chunk, validate_crc=True)
    except Exception as error:  # noqa: BLE001  zstd, CRC and record errors alike: damage
        raise _Damaged(f'a chunk of messages from t = {chunk.message_start_time * 1e-9:.4f} s '
                       f'does not unpack ({_why(error)})') from None


def _lost_text(out: Scan, size: int, pos: int, partial, data_end: bool) -> str:
    last_s = max(m.log_time_ns for m in out.messages) * 1e-9 if out.messages else None
    upto = f' (messages up to t = {last_s:.4f} s are complete)' if last_s is not None else ''
    if data_end:
        # the data section is complete: whatever was cut belongs to the summary (index)
        return 'no message, only the summary section (index and statistics)' + upto
    if partial is None:
        return (f'whatever the recorder would have written after byte {size}: the file ends '
                'on a record boundary before the end of its data section' + upto)
    name, at, length, span = partial
    if span is not None:
        written = size - at - 9
        return (f'the chunk of messages from t = {span[0] * 1e-9:.4f} s to '
                f'{span[1] * 1e-9:.4f} s ({written} of {length} bytes written, '
                f'{1e3 * (span[1] - span[0]) * 1e-9:.1f} ms of recording) and everything '
                f'after it{upto}')
    what = f'{name} record at byte {at}'
    if length is not None:
        what += f' ({size - at - 9} of {length} bytes written)'
    return f'the {what} and everything after it{upto}'


def decode(sc: Scan, topics=None) -> dict:
    """Topic -> list of (log_time_s, decoded message), decoded with the bag's own schemas."""
    from mcap.records import Schema
    from mcap_ros2.decoder import DecoderFactory
    factory = DecoderFactory()
    wanted = set(sc.channels) if topics is None else set(topics) & set(sc.channels)
    decoders = {}
    for topic in wanted:
        info = sc.channels[topic]
        if info.message_encoding != 'cdr' or info.schema_encoding != 'ros2msg':
            raise BagError(f'{sc.path}: topic {topic} is {info.message_encoding!r} with '
                           f'{info.schema_encoding!r} schema; a rig bag has cdr / ros2msg')
        try:
            decoders[topic] = factory.decoder_for(info.message_encoding, Schema(
                id=info.id, name=info.type, encoding=info.schema_encoding,
                data=info.schema_data))
        except Exception as error:  # noqa: BLE001
            raise BagError(f'{sc.path}: the schema of {topic} ({info.type}) does not parse '
                           f'({_why(error)})') from None
    out = {t: [] for t in wanted}
    for k, m in enumerate(sc.messages):
        dec = decoders.get(m.topic)
        if dec is None:
            continue
        try:
            out[m.topic].append((m.log_time_ns * 1e-9, dec(m.data)))
        except Exception as error:  # noqa: BLE001
            raise BagError(f'{sc.path}: corrupt bag: message {k} on {m.topic} does not decode '
                           f'as {sc.channels[m.topic].type} ({_why(error)})') from None
    return {t: v for t, v in out.items() if v}


def read_raw(path, topics=None) -> dict:
    """
    Decode one bag: topic -> list of (log_time_s, message); plus its metadata and warnings.

    ``topics`` limits the decoding (the others are only counted, which is much faster for
    the lockstep topics).  Keys: 'topics', 'metadata', 'truncated', 'error' (what a
    truncation lost), 'counts' (every topic), 'types' (topic -> message type).
    """
    sc = scan(path)
    out = {'topics': decode(sc, topics), 'metadata': sc.metadata, 'truncated': sc.truncated,
           'counts': sc.counts(), 'types': {t: c.type for t, c in sc.channels.items()}}
    if sc.truncated:
        out['error'] = sc.lost
    return out


def _condition_from(meta: dict, msg=None) -> Condition:
    if msg is not None:
        return Condition(float(msg.initial_force_n), float(msg.mouth_opening_m),
                         float(msg.travel_distance_m),
                         float(msg.opener_force_n) if msg.opener_force_n > 0 else None,
                         bool(msg.free_jaw))
    m = meta.get('jaw_rig', {})
    try:
        return Condition(float(m['initial_force_n']), float(m['mouth_opening_m']),
                         float(m['travel_distance_m']), None,
                         m.get('free_jaw') in ('True', 'true'))
    except (KeyError, ValueError):
        raise BagError('no trial condition: neither a /rig/trial_condition message nor '
                       'jaw_rig metadata with the condition') from None


def missing_topics(path, raw: dict, needed=NEEDED) -> None:
    """Raise BagError naming the needed topics a decoded bag lacks."""
    missing = [t for t in needed if t not in raw['topics']]
    if missing:
        where = ' (the bag is truncated)' if raw['truncated'] else ''
        empty = [t for t in missing if raw.get('counts', {}).get(t) == 0]
        how = f' ({", ".join(empty)} recorded without messages)' if empty else ''
        raise BagError(f'{path}: missing topic(s) {", ".join(missing)}{where}{how}; a trial '
                       f'needs {", ".join(needed)}')


def read_trials(path):
    """Trials of one bag or a folder of bags (list of diagnosis.dataset.TrialRecord)."""
    from ..diagnosis.dataset import TrialRecord, calibration_from_metadata
    trials = []
    for f in bag_files(path):
        raw = read_raw(f, topics=NEEDED + (TOPIC_CONDITION,))
        missing_topics(f, raw)
        ft = np.array([_stamp_s(m) for _, m in raw['topics'][TOPIC_FORCE]])
        fv = np.array([m.force_n for _, m in raw['topics'][TOPIC_FORCE]])
        xt = np.array([_stamp_s(m) for _, m in raw['topics'][TOPIC_POSITION]])
        xv = np.array([m.position_m for _, m in raw['topics'][TOPIC_POSITION]])
        conds = [(t, m) for t, m in raw['topics'].get(TOPIC_CONDITION, [])]  # log time
        events = [(_stamp_s(m), m) for _, m in raw['topics'][TOPIC_EVENTS]]
        releases = [t for t, m in events if m.event == RELEASED]
        if not releases:
            raise BagError(f'{f}: no RELEASED event on {TOPIC_EVENTS}: no unloading to analyse')
        ends = [t for t, m in events if m.event == TRIAL_DONE]
        for i, t_rel in enumerate(releases):
            t_end = next((t for t in ends if t > t_rel), None)
            if t_end is None:       # last trial of a bag closed (or cut) before TRIAL_DONE
                t_end = ft[-1]
            t_prev = releases[i - 1] if i else -np.inf
            c_msg = next((m for t, m in reversed(conds) if t <= t_rel), None)
            try:
                cond = _condition_from(raw['metadata'], c_msg)
            except BagError as error:
                raise BagError(f'{f}: {error}') from None
            mf = (ft > t_prev) & (ft <= t_end)
            mx = (xt > t_prev) & (xt <= t_end)
            if mf.sum() < 10:
                continue
            t_f = ft[mf] - t_rel
            trials.append(TrialRecord(cond, t_f, fv[mf], np.interp(t_f, xt[mx] - t_rel, xv[mx]),
                                      subject=raw['metadata'].get('jaw_rig', {}).get(
                                          'subject', ''),
                                      repeat=i + 1, source=str(f),
                                      calibration=calibration_from_metadata(raw['metadata'])))
    if not trials:
        raise BagError(f'{path}: no complete trial found')
    return trials


def canonical(value):
    """
    Return an exact, comparable form of a decoded message (nested tuples, floats as hex).

    Two serializations of one message may differ in their CDR padding bytes (rclpy does not
    clear them), so payloads are compared by value: every field, floats bit for bit (NaN
    included).
    """
    if isinstance(value, float):
        return ('f', value.hex())
    if isinstance(value, (bytes, bytearray, memoryview)):
        return ('b', bytes(value))
    if isinstance(value, (list, tuple)):
        return tuple(canonical(v) for v in value)
    if isinstance(value, np.ndarray):
        return canonical(value.tolist())
    slots = getattr(value, '__slots__', None)
    if slots is not None and not isinstance(value, (str, int)):
        return (type(value).__name__,) + tuple((s, canonical(getattr(value, s))) for s in slots)
    return value


def payloads(path, topics=None) -> dict:
    """Topic -> list of (log_time_ns, canonical decoded message), in recording order."""
    sc = scan(path)
    dec = decode(sc, topics)
    times = {}
    for m in sc.messages:
        if m.topic in dec:
            times.setdefault(m.topic, []).append(m.log_time_ns)
    return {t: [(ns, canonical(msg)) for ns, (_, msg) in zip(times[t], v)]
            for t, v in dec.items()}
