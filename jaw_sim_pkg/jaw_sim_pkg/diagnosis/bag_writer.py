"""
Write synthesized trials as rig bags: the rig's bytes, topics and metadata.

Each trial becomes one bag with the strain-gauge force, the lower-bar position, the trial
events and the trial condition, built by ``recording.messages`` and written through the
rig's own recording path (``nodes.publishing.BagSink``): the frame ids of
``recording.format``, a per-bag running ``sample_index`` from 0 as the rig's sensors
count, the IMPACT event's value as the bar's velocity at the travel distance (Hermite
crossing, as the device times it), the true opener force with its ``opener_force_pinned``
flag, and a ``jaw_rig`` record with ``config_json``.  The metadata carry the hash of the
*registry's* parameter set, as a rig running the baseline model would: nothing about a
hidden mechanism.
"""

from __future__ import annotations

import pathlib

import numpy as np

from ..model.integrator import hermite_crossing
from ..nodes.publishing import BagSink
from ..recording import format as fmt
from ..recording import messages as msgs
from ..recording.cdr import Encoder
from ..recording.mcap_writer import McapBagWriter
from ..recording.metadata import fixture_metadata, rig_metadata
from ..recording.trials import TrialRecord
from ..rig.config import ConfigError, RigConfig, condition_values
from ..rig.lockstep import Event
from .dataset import velocity

RELEASE_SAMPLE_OFFSET = 1000      # the release at sample 1000 (0.1 s into the bag)
TOPICS = (fmt.STRAIN_GAUGE.topic, fmt.POSITION.topic, fmt.EVENTS.topic,
          fmt.TRIAL_CONDITION.topic)


def _cli_values(trial: TrialRecord, dt_s: float, sensors: dict | None = None) -> dict:
    """
    Return the rig parameters of a rig that would record this trial (config_json).

    ``sensors``: sensor settings to declare (rig parameter names, as the rig's own
    config_json), for trials a known rig recorded (an experiment's calibration session).
    """
    c = trial.condition
    values = {**condition_values(c), 'sample_rate_hz': round(1.0 / dt_s, 6),
              'auto_trigger': True, 'realtime': False, 'topics': list(TOPICS)}
    try:
        values = RigConfig.from_values(values).cli_values()
    except ConfigError:      # a condition outside the rig's ranges: the values as given
        pass
    # synthesized sensors are part of what is hidden: the bag declares none of their settings
    # (a rig's config_json does, and the finder takes those as calibration)
    values = {k: v for k, v in values.items() if k not in SENSOR_SETTINGS}
    values.update({k: v for k, v in (sensors or {}).items() if k in SENSOR_SETTINGS})
    return values


SENSOR_SETTINGS = ('noise', 'gauge_noise', 'gauge_bandwidth', 'gauge_gain', 'gauge_offset',
                   'position_noise', 'position_resolution')


def impact(trial: TrialRecord, dt_s: float):
    """(index of the first sample at the travel distance, bar velocity there [m/s]) or None."""
    t, x, travel = trial.t_s, trial.position_m, trial.condition.travel_m
    hit = np.nonzero((t > 0) & (x >= travel))[0]
    if not hit.size or hit[0] == 0:
        return None
    k = int(hit[0])
    v = velocity(x, dt_s)
    s = hermite_crossing(x[k - 1], x[k], v[k - 1], v[k], dt_s, travel)
    return k, float(v[k - 1] + s * (v[k] - v[k - 1]))


def _event(kind: fmt.EventKind, n: int, trial_index: int, value: float, detail: str):
    return msgs.event_to_msg(Event(kind, trial_index, int(n), value, detail))


def write_trial_bag(path, trial: TrialRecord, trial_index: int = 1,
                    sensors: dict | None = None) -> None:
    """
    Write one synthesized trial as a rig bag at ``path`` (replacing one there).

    ``sensors``: sensor settings the bag declares (see ``_cli_values``); none by default.
    """
    c = trial.condition
    dt = float(np.median(np.diff(trial.t_s)))
    samples = np.round(trial.t_s / dt).astype(np.int64) + RELEASE_SAMPLE_OFFSET
    w = McapBagWriter(str(path), overwrite=True, chunk_span_ns=None, library='synth')
    try:
        w.add_metadata(fmt.METADATA_RIG, rig_metadata(c, _cli_values(trial, dt, sensors)))
        if trial.fixture is not None:      # a calibration trial: the fixture, no subject
            w.add_metadata(fmt.METADATA_CALIBRATION, fixture_metadata(trial.fixture))
        sink = BagSink(w, TOPICS)
        first = int(samples[0])
        events = [(first, fmt.EventKind.LOADING, float(trial.force_n[0]),
                   f'trial {trial_index}: {c.label}'),
                  (first, fmt.EventKind.ARMED, c.fstart_n, f'threshold {c.fstart_n:g} N'),
                  (RELEASE_SAMPLE_OFFSET, fmt.EventKind.RELEASED, c.fstart_n,
                   f'threshold {c.fstart_n:g} N reached')]
        hit = impact(trial, dt)
        if hit is not None:
            events.append((int(samples[hit[0]]), fmt.EventKind.IMPACT, hit[1],
                           f'lower bar reached the travel distance {c.travel_m * 1e3:g} mm'))
        events.append((int(samples[-1]), fmt.EventKind.TRIAL_DONE,
                       float(trial.force_n[trial.t_s > 0].max()), f'trial {trial_index} done'))
        sink.sim_time_ns = first * fmt.NS_PER_SAMPLE
        sink.record(fmt.TRIAL_CONDITION.topic, msgs.condition_to_msg(c))
        pending = iter(sorted(events, key=lambda e: (e[0], e[1])))
        nxt = next(pending, None)
        # the sensor samples packed as the rig's device node packs them (recording.cdr)
        gauge, position = Encoder.of(fmt.STRAIN_GAUGE.type), Encoder.of(fmt.POSITION.type)
        for k, n in enumerate(samples.tolist()):
            while nxt is not None and nxt[0] <= n:
                sink.record(fmt.EVENTS.topic, _event(nxt[1], nxt[0], trial_index, nxt[2],
                                                     nxt[3]))
                nxt = next(pending, None)
            t_ns = n * fmt.NS_PER_SAMPLE
            force = float(trial.force_n[k])           # k: the sensors' running counter
            sink.write(fmt.STRAIN_GAUGE.topic,
                       gauge.encode(msgs.gauge_values(n, k, force, force * 2e-3)), t_ns)
            sink.write(fmt.POSITION.topic,
                       position.encode(msgs.position_values(n, k, float(trial.position_m[k]))),
                       t_ns)
        while nxt is not None:
            sink.record(fmt.EVENTS.topic, _event(nxt[1], nxt[0], trial_index, nxt[2], nxt[3]))
            nxt = next(pending, None)
    finally:
        w.close()


def write_set(folder, trials) -> list[pathlib.Path]:
    """Write every trial as bags/trial_NNNN.mcap in ``folder`` (order as given)."""
    folder = pathlib.Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for i, tr in enumerate(trials):
        p = folder / f'trial_{i + 1:04d}.mcap'
        write_trial_bag(p, tr, i + 1)
        paths.append(p)
    return paths
