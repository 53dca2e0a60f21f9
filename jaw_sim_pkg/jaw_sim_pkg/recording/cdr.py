"""
CDR encoding of rig messages straight from their values, without a ROS message object.

Contract: ``Encoder.of('pkg/msg/Type').encode(values)`` returns the little-endian plain CDR
payload (4-byte encapsulation header, then the fields) that ``rclpy.serialization`` would
give for a message holding the same values, and that it, rosbag2 and the mcap readers
decode back to that message (tests/test_recording_format.py checks every rig type against
rclpy).  ``values`` is the message's fields in .msg order with nested messages flattened
(a Header is ``sec, nanosec, frame_id``); a ``T[]`` field takes anything with the buffer
protocol of that element type (a float64 numpy array, ``bytes`` for uint8/bool).

Why: at 10 kHz the rig's cost was building ROS message objects and having rclpy convert
and serialize each (~30 k per simulated second); the layout of a message is fixed, so its
bytes can be packed from the numbers in one ``struct`` call per run of fixed-size fields.
The layout comes from the installed .msg files, the same text the bag's schemas carry.
Padding is zero (rclpy's is whatever was in memory; readers skip it).  No rclpy here.
"""

from __future__ import annotations

import array
import struct
import sys

import numpy as np

from .mcap_writer import _FIELD, _msg_text

ENCAPSULATION = b'\x00\x01\x00\x00'     # CDR, little endian
_PRIMITIVE = {   # ros type -> (struct code, size = alignment)
    'bool': ('?', 1), 'byte': ('B', 1), 'char': ('B', 1), 'uint8': ('B', 1), 'int8': ('b', 1),
    'int16': ('h', 2), 'uint16': ('H', 2), 'int32': ('i', 4), 'uint32': ('I', 4),
    'int64': ('q', 8), 'uint64': ('Q', 8), 'float32': ('f', 4), 'float64': ('d', 8),
}
_BUILTIN = {'builtin_interfaces/Time': [('int32', 'sec'), ('uint32', 'nanosec')],
            'builtin_interfaces/Duration': [('int32', 'sec'), ('uint32', 'nanosec')]}
_U32 = struct.Struct('<I')
_PADS = tuple(b'\x00' * k for k in range(8))


def _fields(pkg: str, name: str) -> list[tuple[str, str]]:
    """Return (type, name) of each field of pkg/name; no constants; types as pkg/Name."""
    key = f'{pkg}/{name}'
    if key in _BUILTIN:
        return _BUILTIN[key]
    out = []
    for line in _msg_text(pkg, name).splitlines():
        line = line.split('#', 1)[0].strip()
        m = _FIELD.match(line) if line else None
        if m is None or m.group(4).startswith('='):
            continue
        ftype, array = m.group(1), m.group(2) or ''
        if ftype not in _PRIMITIVE and ftype != 'string':
            parts = ftype.split('/')
            ftype = f'{parts[0]}/{parts[-1]}' if len(parts) > 1 else f'{pkg}/{ftype}'
        out.append((ftype + array, m.group(3)))
    return out


def _flatten(pkg: str, name: str) -> list[tuple]:
    """Return the leaves of a type: ('fixed', code, size) | ('string',) | ('seq', code, size)."""
    leaves = []
    for ftype, _ in _fields(pkg, name):
        if ftype.endswith('[]'):
            base = ftype[:-2]
            if base not in _PRIMITIVE:
                raise NotImplementedError(f'{pkg}/{name}: sequence of {base}')
            leaves.append(('seq',) + _PRIMITIVE[base])
        elif '[' in ftype:
            raise NotImplementedError(f'{pkg}/{name}: fixed array {ftype}')
        elif ftype in _PRIMITIVE:
            leaves.append(('fixed',) + _PRIMITIVE[ftype])
        elif ftype == 'string':
            leaves.append(('string',))
        else:
            dpkg, dname = ftype.split('/')
            leaves.extend(_flatten(dpkg, dname))
    return leaves


class _Run:
    """Consecutive fixed-size fields: one struct per alignment of the run's first byte."""

    def __init__(self, fields):
        self.n = len(fields)
        self.by_offset = []
        for start in range(8):
            fmt, off = '<', start
            for code, size in fields:
                pad = -off % size
                fmt += 'x' * pad + code
                off += pad + size
            self.by_offset.append(struct.Struct(fmt))


class Encoder:
    """The CDR encoder of one message type (build with ``Encoder.of``)."""

    _cache: dict = {}

    def __init__(self, full_type: str):
        pkg, _, name = full_type.split('/')
        self.type = full_type
        ops = []       # ('run', _Run) | ('string', ()) | ('seq', (code, size))
        fixed = []
        for leaf in _flatten(pkg, name):
            if leaf[0] == 'fixed':
                fixed.append(leaf[1:])
                continue
            if fixed:
                ops.append(('run', _Run(fixed)))
                fixed = []
            ops.append((leaf[0], leaf[1:]))
        if fixed:
            ops.append(('run', _Run(fixed)))
        self.n_values = sum(op[1].n if op[0] == 'run' else 1 for op in ops)
        self.encode = _compile(full_type, ops, self.n_values)

    @classmethod
    def of(cls, full_type: str) -> 'Encoder':
        """Return the (cached) encoder of 'pkg/msg/Type'."""
        enc = cls._cache.get(full_type)
        if enc is None:
            enc = cls._cache[full_type] = cls(full_type)
        return enc


def _compile(full_type: str, ops, n_values: int):
    """
    Return ``encode(values) -> bytes`` for ``ops``, written out as straight-line Python.

    One function per type, with no loop over the fields and no dispatch on their kind:
    what the generic loop cost per field was most of the encoding time.  The offset is
    tracked at run time only after the first variable-length field.
    """
    env = {'ENC': ENCAPSULATION, 'PADS': _PADS, 'U32': _U32.pack, 'SEQ': _sequence_bytes,
           'N': n_values, 'TYPE': full_type, 'NDARRAY': np.ndarray}
    names = [f'v{i}' for i in range(n_values)]
    src = ['def encode(values):',
           '    if len(values) != N:',
           "        raise ValueError(f'{TYPE}: {len(values)} values for {N} fields')",
           f'    ({", ".join(names)},) = values',
           '    parts = [ENC]']
    known = 0          # the offset while it is known when the code is written; None after
    i = 0
    for k, (kind, arg) in enumerate(ops):
        if kind == 'run':
            args = ', '.join(names[i:i + arg.n])
            i += arg.n
            if known is not None:
                env[f'S{k}'] = arg.by_offset[known & 7]
                src.append(f'    parts.append(S{k}.pack({args}))')
                known += env[f'S{k}'].size
                if ops[k + 1:] and ops[k + 1][0] != 'run':
                    src.append(f'    off = {known}')
            else:
                env[f'R{k}'] = arg.by_offset
                src += [f'    s = R{k}[off & 7]', f'    parts.append(s.pack({args}))',
                        '    off += s.size']
            continue
        v = names[i]
        i += 1
        if known is not None and k == 0:
            src.append('    off = 0')
        known = None
        if kind == 'string':
            src += [f"    d = {v}.encode() + b'\\x00'", '    pad = -off & 3',
                    '    parts += (PADS[pad], U32(len(d)), d)', '    off += pad + 4 + len(d)']
            continue
        code, size = arg
        # a native numpy array of the element type (the rig's blocks): its bytes directly
        fast = (f'{v}.tobytes() if type({v}) is NDARRAY and {v}.dtype.char == {code!r} '
                f'else ') if _LITTLE else ''
        src += [f'    d = {fast}SEQ({v}, {code!r})', '    pad = -off & 3', '    off += pad + 4']
        if size == 1:
            src += ['    parts += (PADS[pad], U32(len(d)), d)', '    off += len(d)']
        else:
            src += [f'    inner = -off & {size - 1} if d else 0',
                    f'    parts += (PADS[pad], U32(len(d) // {size}), PADS[inner], d)',
                    '    off += inner + len(d)']
    src.append("    return b''.join(parts)")
    exec('\n'.join(src), env)      # noqa: S102  (our own text, from the .msg layout)
    return env['encode']


_LITTLE = sys.byteorder == 'little'


def _sequence_bytes(v, code: str) -> bytes:
    """Return the little-endian bytes of a sequence of ``code`` elements (array, list)."""
    if type(v) is np.ndarray and v.dtype.char == code and _LITTLE:   # the usual case
        return v.tobytes()
    if isinstance(v, (bytes, bytearray)):
        return bytes(v)
    if isinstance(v, np.ndarray) and v.dtype.char == code and _LITTLE:
        return v.tobytes()
    if isinstance(v, list) and _LITTLE and code != '?':
        return array.array(code, v).tobytes()     # a short list: faster than numpy
    return np.ascontiguousarray(v, dtype=np.dtype(code).newbyteorder('<')).tobytes()
