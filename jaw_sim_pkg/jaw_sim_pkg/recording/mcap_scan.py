"""
Walk an MCAP bag record by record, without ROS: channels, raw messages, metadata, damage.

The file is walked record by record rather than through its summary section, so that a bag
whose recorder was killed still gives every message of its complete chunks, and a damaged
bag is told apart from a cut one: a cut bag gives a ``TruncatedBagWarning`` that says what
was lost, a damaged, empty or foreign file a ``BagError`` that names the file and what is
wrong.  mcap's own record classes parse each record.
"""

from __future__ import annotations

import dataclasses
import io
import pathlib
import struct
import warnings
import zlib

from mcap import records as R
from mcap.data_stream import ReadDataStream
from mcap.stream_reader import breakup_chunk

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
    profile: str = ''         # the Header record's profile ('ros2' for a rig bag)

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


def _record(cls, body: bytes, *args):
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
    path = pathlib.Path(path)
    walk = _Walker(path, _read(path))
    try:
        walk.run()
    except _Damaged as damage:
        raise BagError(f'{path}: corrupt bag: {damage}') from None
    out = walk.finish()
    if out.truncated:
        warnings.warn(f'{path}: truncated bag (recorder killed?): read {len(out.messages)} '
                      f'complete messages; lost: {out.lost}', TruncatedBagWarning, stacklevel=2)
    return out


def _read(path: pathlib.Path) -> bytes:
    """Return the file's bytes, or raise BagError for a folder, an unreadable or a foreign file."""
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
    return data


class _Walker:
    """One walk over a bag's records: each opcode has its handler (``_HANDLERS``)."""

    def __init__(self, path: pathlib.Path, data: bytes):
        self.path, self.data, self.size = path, data, len(data)
        self.ends_with_footer = self.size >= 16 and data[-8:] == MAGIC
        self.schemas: dict[int, object] = {}
        self.by_id: dict[int, ChannelInfo] = {}
        self.out = Scan(path, {}, [], {})
        self.stats_count = None
        self.partial = None                  # (record name, pos, declared length, chunk span)
        self.footer = False
        self.data_end = False
        self.pos = 8

    def run(self) -> None:
        """Walk the records up to the footer or the cut (raises _Damaged)."""
        data, size = self.data, self.size
        while self.pos < size and not self.footer:
            pos = self.pos
            if pos + 9 > size:
                self.partial = ('record header', pos, None, None)
                return
            opcode = data[pos]
            (length,) = _U64.unpack_from(data, pos + 1)
            end = pos + 9 + length
            name = _RECORD_NAMES.get(opcode, f'opcode 0x{opcode:02x}')
            if opcode == 0:
                raise _Damaged(f'invalid record opcode 0x00 at byte {pos}')
            if end > size:
                self._cut(opcode, name, pos, length)
                return
            handler = _HANDLERS.get(opcode)
            if handler is not None:
                try:
                    handler(self, data[pos + 9:end], length)
                except _Damaged:
                    raise
                except Exception as error:  # noqa: BLE001  any parse failure of a whole record
                    raise _Damaged(f'{name} record at byte {pos} is damaged '
                                   f'({_why(error)})') from None
            self.pos = end

    def _cut(self, opcode: int, name: str, pos: int, length: int) -> None:
        """Note a record that runs past the end: a cut file, or damage in a finished one."""
        if self.ends_with_footer:
            # the file was finished (footer and magic at its end): a length that runs past
            # the end is damage, not a cut
            raise _Damaged(f'{name} record at byte {pos} claims {length} bytes, beyond the '
                           f'end of the file ({self.size} bytes)')
        span = None
        if opcode == _OP_CHUNK and self.size - pos - 9 >= _CHUNK_TIMES.size:
            span = _CHUNK_TIMES.unpack_from(self.data, pos + 9)[:2]
        self.partial = (name, pos, length, span)

    def finish(self) -> Scan:
        """Check what the walk found against the statistics and the footer; return the scan."""
        out, path, size, pos = self.out, self.path, self.size, self.pos
        if self.footer and self.data[pos:pos + 8] != MAGIC and pos < size:
            raise BagError(f'{path}: corrupt bag: no MCAP magic after the footer')
        if self.stats_count is not None and self.stats_count != len(out.messages):
            raise BagError(f'{path}: corrupt bag: its statistics count {self.stats_count} '
                           f'messages, the chunks hold {len(out.messages)}')
        if not self.footer:
            out.truncated = True
            out.lost = _lost_text(out, size, pos, self.partial, self.data_end)
        if not out.messages:
            if out.truncated:
                raise BagError(f'{path}: truncated bag ({size} bytes) with no complete '
                               f'message: {out.lost}')
            raise BagError(f'{path}: the bag holds no messages (an empty recording)')
        return out

    # --- one handler per record kind ------------------------------------------------------
    def _header(self, body, length):
        self.out.profile = _record(R.Header, body).profile

    def _schema(self, body, length):
        self._add_schema(_record(R.Schema, body))

    def _channel(self, body, length):
        self._add_channel(_record(R.Channel, body))

    def _message(self, body, length):
        self._add_message(_record(R.Message, body, length))

    def _chunk(self, body, length):
        for rec in _chunk_records(_record(R.Chunk, body)):
            if isinstance(rec, R.Schema):
                self._add_schema(rec)
            elif isinstance(rec, R.Channel):
                self._add_channel(rec)
            elif isinstance(rec, R.Message):
                self._add_message(rec)

    def _metadata(self, body, length):
        md = _record(R.Metadata, body)
        self.out.metadata[md.name] = dict(md.metadata)

    def _data_end_record(self, body, length):
        crc = _record(R.DataEnd, body).data_section_crc
        if crc and zlib.crc32(self.data[:self.pos]) != crc:
            raise _Damaged('the data section fails its CRC check')
        self.data_end = True

    def _statistics(self, body, length):
        self.stats_count = _record(R.Statistics, body).message_count

    def _footer(self, body, length):
        self.footer = True

    def _add_schema(self, s):
        self.schemas[s.id] = s

    def _add_channel(self, c):
        s = self.schemas.get(c.schema_id)
        if c.schema_id != 0 and s is None:
            raise _Damaged(f'channel {c.topic} refers to schema {c.schema_id}, which the bag '
                           'does not hold')
        info = ChannelInfo(c.id, c.topic, s.name if s else '', c.message_encoding,
                           s.encoding if s else '', bytes(s.data) if s else b'',
                           dict(c.metadata))
        self.by_id[c.id] = info
        self.out.channels.setdefault(c.topic, info)

    def _add_message(self, m):
        info = self.by_id.get(m.channel_id)
        if info is None:
            raise _Damaged(f'a message refers to channel {m.channel_id}, which the bag does '
                           'not hold')
        self.out.messages.append(RawMessage(info.topic, m.log_time, m.publish_time, m.sequence,
                                            bytes(m.data)))


_HANDLERS = {_OP_HEADER: _Walker._header, _OP_SCHEMA: _Walker._schema,
             _OP_CHANNEL: _Walker._channel, _OP_MESSAGE: _Walker._message,
             _OP_CHUNK: _Walker._chunk, _OP_METADATA: _Walker._metadata,
             _OP_DATA_END: _Walker._data_end_record, _OP_STATISTICS: _Walker._statistics,
             _OP_FOOTER: _Walker._footer}


def _why(error) -> str:
    text = str(error) or type(error).__name__
    return text if len(text) < 120 else text[:117] + '...'


def _chunk_records(chunk):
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
