"""
Write a ``rig.lockstep.run_offline`` result as the bag the ROS rig's recorder would write.

The messages are built as the rig's nodes build them (stamps, frame ids, running sample
counters, sensor blocks, per-sample topics at the display rate, /jaw/state every
``state_decimation`` samples, the trial condition after each LOADING event) and go through
the rig's own recording path (``nodes.publishing.BagSink`` over ``mcap_writer``) with the
recorder's metadata.  The payloads are therefore those of a ROS rig run with the same
configuration, field by field; tests/test_experiment.py checks it.  Only the measurement
topics can be written: the lockstep's own traffic (/clock, /rig/bar_state_block,
/rig/resistance_block) is not part of an ``OfflineRun``.
"""

from __future__ import annotations

from rclpy.serialization import serialize_message

from ..model import layout as L
from ..nodes.publishing import BagSink
from ..rig import config as rc
from . import format as fmt
from . import messages as msgs
from .mcap_writer import McapBagWriter
from .metadata import rig_metadata

MEASUREMENT_TOPICS = (fmt.SENSOR_BLOCK.topic, fmt.STRAIN_GAUGE.topic, fmt.POSITION.topic,
                      fmt.RESISTANCE.topic, fmt.JAW_STATE.topic, fmt.EVENTS.topic,
                      fmt.TRIAL_CONDITION.topic)


def messages(run, config: rc.RigConfig, params=None) -> list:
    """
    Return (log_time_ns, topic, message) of everything the rig publishes on recorded topics.

    Each topic keeps the order in which its node publishes (the recorder's order too: one
    reliable publisher per topic), so an event stamped at an earlier sample than the one
    before it (ARMED at the sample before its trial's LOADING) stays after it.
    """
    topics = set(config.topics)
    out = []                      # (sort time, log time, topic, message)
    ns = fmt.NS_PER_SAMPLE
    if fmt.SENSOR_BLOCK.topic in topics and run.block_samples is not None:
        k = 0
        for size in run.block_samples.tolist():
            if size:
                sl = slice(k, k + size)
                t = int(run.sample[k]) * ns
                out.append((t, t, fmt.SENSOR_BLOCK.topic, msgs.sensor_block_msg(
                    run.sample[sl].tolist(), run.counter[sl].tolist(),
                    run.force_n[sl].tolist(), run.bridge_mv_v[sl].tolist(),
                    run.position_m[sl].tolist(), run.holding[sl].tolist(),
                    run.resistance[sl], config.decimation)))
            k += size
    every = config.display_every
    for j, n in enumerate(run.sample.tolist()):
        counter = int(run.counter[j])
        if counter % every:
            continue
        t = n * ns
        if fmt.STRAIN_GAUGE.topic in topics:
            out.append((t, t, fmt.STRAIN_GAUGE.topic, msgs.gauge_msg(
                n, counter, run.force_n[j], run.bridge_mv_v[j])))
        if fmt.POSITION.topic in topics:
            out.append((t, t, fmt.POSITION.topic,
                        msgs.position_msg(n, counter, run.position_m[j])))
        if fmt.RESISTANCE.topic in topics:
            out.append((t, t, fmt.RESISTANCE.topic, msgs.resistance_msg(
                n, counter, run.holding[j], run.resistance[j])))
    latest = 0
    for e in run.events:
        latest = max(latest, e.sample * ns)
        if fmt.EVENTS.topic in topics:
            out.append((latest, e.sample * ns, fmt.EVENTS.topic, msgs.event_to_msg(e)))
        if e.kind == fmt.EventKind.LOADING and fmt.TRIAL_CONDITION.topic in topics:
            # the device publishes the trial's condition right after its LOADING event; the
            # recorder stamps an unstamped message with the latest simulated time it saw
            out.append((latest, latest, fmt.TRIAL_CONDITION.topic,
                        msgs.condition_to_msg(config.condition(), params)))
    if fmt.JAW_STATE.topic in topics:
        dec = config.state_decimation
        recruit = run.jaw[:, [L.CH['closer_recruitment'], L.CH['opener_recruitment']]]
        counter = 0
        for i, n in enumerate(run.jaw_sample.tolist()):
            if n % dec == 0:
                out.append((n * ns, n * ns, fmt.JAW_STATE.topic,
                            msgs.jaw_state_msg(n, counter, run.jaw[i], recruit[i])))
                counter += 1
    rank = {t: i for i, t in enumerate(MEASUREMENT_TOPICS)}
    # file order: by simulated time, the device's topics before the simulator's at a tie
    # (a stable sort: within a topic the publication order stays)
    out.sort(key=lambda m: (m[0], rank.get(m[2], len(rank))))
    return [m[1:] for m in out]


def write(path, run, config: rc.RigConfig, params=None, extra_metadata=None,
          chunk_size: int | None = None) -> dict:
    """
    Write ``run`` to ``path`` as a rig bag; return the messages per topic.

    ``chunk_size`` (bytes) overrides the recorder's chunk size (smaller chunks lose less
    when a writer is killed; the tests use it to cut bags between chunks).
    """
    missing = [t for t in config.topics if t not in MEASUREMENT_TOPICS]
    if missing:
        raise ValueError(f'the offline path cannot record {", ".join(missing)} (lockstep '
                         f'traffic); record only {", ".join(MEASUREMENT_TOPICS)}')
    # written from memory in one go (experiment: to a .part file): no time-bounded chunks
    w = McapBagWriter(str(path), chunk_span_ns=None, overwrite=True,
                      **({} if chunk_size is None else {'chunk_size': chunk_size}))
    try:
        w.add_metadata(fmt.METADATA_RIG, rig_metadata(config.condition(), config.cli_values(),
                                                      params))
        sink = BagSink(w, config.topics)        # the rig's own recording path
        for t, topic, msg in messages(run, config, params):
            sink.write(topic, serialize_message(msg), t)
            if topic == fmt.TRIAL_CONDITION.topic:
                sink.condition_metadata(msg)
        if extra_metadata:
            for name, record in extra_metadata.items():
                w.add_metadata(name, record)
    finally:
        w.close()
    return dict(w.counts)
