"""
Write synthesized trials as rig bags: the recorder's MCAP layout, topics and metadata.

Each trial becomes one bag with the strain-gauge force, the lower-bar position, the trial
events and the trial condition, stamped in simulated time exactly as the rig stamps them.
The metadata carry what the rig writes (software version, condition, and the hash of the
*registry's* parameter set, as a rig running the baseline model would): nothing about a
hidden mechanism.
"""

from __future__ import annotations

import pathlib

import numpy as np

from ..model.parameters import defaults, parameter_hash
from .dataset import TrialRecord

RELEASE_SAMPLE_OFFSET = 1000      # the release at sample 1000 (0.1 s into the bag)


def write_trial_bag(path, trial: TrialRecord, trial_index: int = 1) -> None:
    """Write one synthesized trial as a rig bag at ``path``."""
    from jaw_interfaces.msg import LowerBarPosition, StrainGaugeForce, TrialCondition, TrialEvent
    from rclpy.serialization import serialize_message

    from ..nodes import messages as mm
    from ..nodes.mcap_bag import McapBagWriter, type_name
    from ..nodes.recorder_node import software_version
    from ..rig import config as rc

    c = trial.condition
    w = McapBagWriter(str(path))
    w.add_metadata('jaw_rig', {
        'software_version': software_version(), 'parameter_hash': parameter_hash(defaults()),
        'condition': c.label, 'initial_force_n': c.fstart_n, 'mouth_opening_m': c.mouth_opening_m,
        'travel_distance_m': c.travel_m, 'opener_force_n': '', 'free_jaw': c.free_jaw})
    topics = {rc.TOPIC_STRAIN_GAUGE: StrainGaugeForce, rc.TOPIC_POSITION: LowerBarPosition,
              rc.TOPIC_EVENTS: TrialEvent, rc.TOPIC_TRIAL_CONDITION: TrialCondition}
    for topic, t in topics.items():
        w.add_topic(topic, type_name(t), latched=topic == rc.TOPIC_TRIAL_CONDITION)
    dt = float(np.median(np.diff(trial.t_s)))
    samples = np.round(trial.t_s / dt).astype(np.int64) + RELEASE_SAMPLE_OFFSET

    def put(topic, msg, n):
        ns = int(n) * mm.NS_PER_SAMPLE
        w.write(topic, serialize_message(msg), ns, ns)

    first = int(samples[0])
    put(rc.TOPIC_TRIAL_CONDITION, TrialCondition(
        initial_force_n=c.fstart_n, mouth_opening_m=c.mouth_opening_m,
        travel_distance_m=c.travel_m, opener_force_n=0.0, free_jaw=c.free_jaw, label=c.label),
        first)
    events = [(first, 0, c.fstart_n), (first, 1, c.fstart_n),
              (RELEASE_SAMPLE_OFFSET, 2, c.fstart_n)]
    hit = np.nonzero((trial.t_s > 0) & (trial.position_m >= c.travel_m))[0]
    if hit.size:
        events.append((int(samples[hit[0]]), 3, float('nan')))
    events.append((int(samples[-1]), 4, float(trial.force_n[trial.t_s > 0].max())))
    ev = iter(sorted(events))
    nxt = next(ev, None)
    for k, n in enumerate(samples):
        while nxt is not None and nxt[0] <= n:
            e = TrialEvent(event=nxt[1], trial_index=trial_index, value=nxt[2], detail='',
                           sample_index=int(nxt[0]), by_service=False)
            e.header.stamp = mm.stamp_of_sample(nxt[0])
            put(rc.TOPIC_EVENTS, e, nxt[0])
            nxt = next(ev, None)
        stamp = mm.stamp_of_sample(n)
        f = StrainGaugeForce(sample_index=int(n), force_n=float(trial.force_n[k]),
                             bridge_signal_mv_per_v=float(trial.force_n[k]) * 2e-3)
        f.header.stamp = stamp
        put(rc.TOPIC_STRAIN_GAUGE, f, n)
        x = LowerBarPosition(sample_index=int(n), position_m=float(trial.position_m[k]))
        x.header.stamp = stamp
        put(rc.TOPIC_POSITION, x, n)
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
