"""
Decode the raw messages of a scanned bag with the bag's own schemas (mcap-ros2-support).

No ROS needed: any Python with the ``mcap`` packages reads a rig bag.  ``canonical`` gives
an exact, comparable form of a decoded message (floats bit for bit).
"""

from __future__ import annotations

import numpy as np
from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory

from .mcap_scan import BagError, Scan, _why, scan


def decode(sc: Scan, topics=None) -> dict:
    """Topic -> list of (log_time_s, decoded message), decoded with the bag's own schemas."""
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
