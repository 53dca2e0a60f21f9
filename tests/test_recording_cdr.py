"""
Messages published by value (recording.cdr) are the messages the nodes built before.

For every high-rate rig message, the CDR bytes packed from the values decode, through rclpy
and through the mcap reader the analysis uses, to exactly the message that the
``*_to_msg`` conversion builds from the same lockstep records.  And the MCAP that
``ChunkWriter`` lays out passes mcap's own reader with CRCs checked, summary and all.
"""

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.records import Schema
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock

from jaw_interfaces.msg import (BarStateBlock, DeviceResistance, JawState, LowerBarPosition,
                                ResistanceBlock, SensorBlock, StrainGaugeForce)
from jaw_sim_pkg.recording import format as fmt
from jaw_sim_pkg.recording import messages as msgs
from jaw_sim_pkg.recording.cdr import Encoder
from jaw_sim_pkg.recording.mcap_writer import McapBagWriter, message_definition, type_name
from jaw_sim_pkg.rig import lockstep as ls
from jaw_sim_pkg.rig.config import RigConfig


@pytest.fixture(scope='module')
def records():
    """Every block and reply of a short trial, with the device's sensor output."""
    cfg = RigConfig.from_values({'auto_trigger': True, 'realtime': False, 'ramp_rate': 5000,
                                 'noise': True})
    sim, dev = ls.SimulatorEndpoint(cfg), ls.DeviceEndpoint(cfg)
    bar = sim.first_block()
    out = []
    while bar is not None:
        reply, samples = dev.on_bar_state(bar)
        final, nxt = sim.on_resistance(reply)
        out.append((bar, reply, samples, final))
        bar = nxt
    return cfg, out


def _same(values, msg):
    """The CDR of ``values`` decodes (rclpy and mcap_ros2) to ``msg``."""
    full = type_name(type(msg))
    data = Encoder.of(full).encode(values)
    assert deserialize_message(data, type(msg)) == msg
    decoder = DecoderFactory().decoder_for('cdr', Schema(
        id=1, name=full, encoding='ros2msg', data=message_definition(full).encode()))
    decoded = decoder(data)
    for name in msg.get_fields_and_field_types():
        if name in ('header', 'condition', 'clock'):
            continue
        a, b = (_array(getattr(m, name)) for m in (decoded, msg))
        assert np.array_equal(a, b), (full, name)


def _array(v):
    return np.frombuffer(v, np.uint8) if isinstance(v, (bytes, bytearray)) else np.asarray(v)


def test_lockstep_messages_by_value_equal_the_built_ones(records):
    _, out = records
    starts = 0
    for bar, reply, _, _ in out:
        _same(msgs.bar_block_values(bar, 77), msgs.bar_block_to_msg(bar, 77))
        first = bar.first_sample + bar.steps
        _same(msgs.reply_values(reply, first, 77), msgs.reply_to_msg(reply, first, 77))
        starts += reply.condition is not None
    assert starts == 1       # the START_TRIAL reply's condition is in it too


def test_sensor_and_state_messages_by_value_equal_the_built_ones(records):
    cfg, out = records
    blocks = 0
    for _, _, s, final in out:
        for i in range(len(final.rows)):
            n = final.first_sample + i
            _same(msgs.jaw_state_values(n, i, final.rows[i], final.recruitment[i]),
                  msgs.jaw_state_msg(n, i, final.rows[i], final.recruitment[i]))
        if len(final.rows):
            _same(msgs.stamp_values(n), Clock(clock=msgs.stamp_of_sample(n)))
        if not s.size:      # the block's sensor samples (arrays)
            continue
        blocks += 1
        _same(msgs.sensor_block_values(s.sample, s.counter, s.force_n, s.bridge_mv_v,
                                     s.position_m, s.holding, s.resistance, cfg.decimation),
              msgs.sensor_block_msg(s.sample, s.counter, s.force_n, s.bridge_mv_v, s.position_m,
                                  s.holding, s.resistance, cfg.decimation))
        j = 0
        stamp = msgs.stamp_values(s.sample[j])
        header = dict(stamp=msgs.stamp_of_sample(s.sample[j]))
        g = StrainGaugeForce(sample_index=int(s.counter[j]), force_n=s.force_n[j],
                             bridge_signal_mv_per_v=s.bridge_mv_v[j])
        g.header.stamp, g.header.frame_id = header['stamp'], fmt.STRAIN_GAUGE.frame_id
        _same(stamp + (fmt.STRAIN_GAUGE.frame_id, s.counter[j], s.force_n[j],
                       s.bridge_mv_v[j]), g)
        _same(msgs.gauge_values(s.sample[j], s.counter[j], s.force_n[j], s.bridge_mv_v[j]), g)
        assert msgs.gauge_msg(s.sample[j], s.counter[j], s.force_n[j], s.bridge_mv_v[j]) == g
        x = LowerBarPosition(sample_index=int(s.counter[j]), position_m=s.position_m[j])
        x.header.stamp, x.header.frame_id = header['stamp'], fmt.POSITION.frame_id
        _same(stamp + (fmt.POSITION.frame_id, s.counter[j], s.position_m[j]), x)
        _same(msgs.position_values(s.sample[j], s.counter[j], s.position_m[j]), x)
        assert msgs.position_msg(s.sample[j], s.counter[j], s.position_m[j]) == x
        r = DeviceResistance(sample_index=int(s.counter[j]), solenoid_holding=bool(s.holding[j]))
        (r.f_resistance_n, r.f_offset_n, r.f_magnet_n, r.f_vibration_n,
         r.f_end_n) = s.resistance[j].tolist()
        r.header.stamp, r.header.frame_id = header['stamp'], fmt.RESISTANCE.frame_id
        _same(stamp + (fmt.RESISTANCE.frame_id, s.counter[j], bool(s.holding[j]),
                       *s.resistance[j].tolist()), r)
        _same(msgs.resistance_values(s.sample[j], s.counter[j], s.holding[j], s.resistance[j]), r)
        assert msgs.resistance_msg(s.sample[j], s.counter[j], s.holding[j], s.resistance[j]) == r
    assert blocks > 100


def test_wrong_number_of_values_is_refused():
    with pytest.raises(ValueError, match='values for'):
        Encoder.of('rosgraph_msgs/msg/Clock').encode((1,))


def test_chunk_writer_file_passes_mcap_reader_with_crcs(tmp_path):
    path = str(tmp_path / 'w.mcap')
    w = McapBagWriter(path)
    for ch in (fmt.CLOCK, fmt.EVENTS, fmt.STRAIN_GAUGE):
        w.add_topic(ch.topic, ch.type)
    w.add_metadata('jaw_rig', {'a': 'b'})
    enc = Encoder.of(fmt.CLOCK.type)
    for n in range(200):          # 20 ms: twenty 1 ms chunks
        w.write(fmt.CLOCK.topic, enc.encode(msgs.stamp_values(n)), n * 100_000, n * 100_000)
    w.close()
    with open(path, 'rb') as f:
        records = list(StreamReader(f, validate_crcs=True).records)
    assert records
    with open(path, 'rb') as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary.statistics.message_count == 200
        assert summary.statistics.chunk_count == len(summary.chunk_indexes) == 20
        assert [m.log_time for _, _, m in reader.iter_messages()] == [
            n * 100_000 for n in range(200)]
        assert [m.metadata for m in reader.iter_metadata()] == [{'a': 'b'}]
    for full in (BarStateBlock, ResistanceBlock, SensorBlock, JawState):
        assert Encoder.of(type_name(full)).n_values > 5
