"""
Read rig bags (MCAP, rosbag2 layout) into trials aligned to the release, without ROS.

The bag code itself lives in ``recording`` (``mcap_scan`` walks a file, ``decode`` decodes
with the bag's own schemas); this module keeps the names analysis and the mismatch finder
use, and splits a bag into trials: each starts at a RELEASED event and takes the condition
last published on /rig/trial_condition (or, without one, the bag's ``jaw_rig`` metadata).
A trial's samples start after the previous trial's release, so the pre-release hold and
ramp are kept (t < 0).

A folder of bags is one data set only if its bags were recorded with one parameter set: a
folder mixing parameter hashes is refused (a BagError naming two files), and one mixing
software versions is read with a ``MixedBagsWarning``.
"""

from __future__ import annotations

import warnings

from ..recording import format as fmt
from ..recording.decode import canonical, decode, payloads  # noqa: F401  (re-exported)
from ..recording.mcap_scan import (BagError, ChannelInfo, RawMessage, Scan,  # noqa: F401
                                   TruncatedBagWarning, bag_files, scan)
from ..recording.samples import sensor_samples
from ..recording.trials import split as split_trials

TOPIC_FORCE = fmt.STRAIN_GAUGE.topic
TOPIC_POSITION = fmt.POSITION.topic
TOPIC_EVENTS = fmt.EVENTS.topic
TOPIC_CONDITION = fmt.TRIAL_CONDITION.topic
TOPIC_RESISTANCE = fmt.RESISTANCE.topic
TOPIC_JAW_STATE = fmt.JAW_STATE.topic
TOPIC_SENSOR_BLOCK = fmt.SENSOR_BLOCK.topic
NEEDED = tuple(c.topic for c in fmt.MEASUREMENT)
LOADING, ARMED, RELEASED, IMPACT, TRIAL_DONE = (int(k) for k in fmt.EventKind)
EVENT_NAMES = fmt.EVENT_NAMES


class MixedBagsWarning(UserWarning):
    """A folder whose bags come from different software versions (read together anyway)."""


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


def _condition_from(meta: dict, msg=None):
    if msg is not None:
        return fmt.condition_from_fields(msg)
    try:
        return fmt.condition_from_fields(meta.get(fmt.METADATA_RIG, {}))
    except (KeyError, TypeError, ValueError):
        raise BagError('no trial condition: neither a /rig/trial_condition message nor '
                       'jaw_rig metadata with the condition') from None


def missing_topics(path, raw: dict, needed=NEEDED) -> None:
    """Raise BagError naming the needed topics a decoded bag lacks (blocks replace sensors)."""
    if raw['topics'].get(TOPIC_SENSOR_BLOCK):
        needed = tuple(c.topic for c in fmt.MEASUREMENT_BLOCKS)
    missing = [t for t in needed if t not in raw['topics']]
    if missing:
        where = ' (the bag is truncated)' if raw['truncated'] else ''
        empty = [t for t in missing if raw.get('counts', {}).get(t) == 0]
        how = f' ({", ".join(empty)} recorded without messages)' if empty else ''
        raise BagError(f'{path}: missing topic(s) {", ".join(missing)}{where}{how}; a trial '
                       f'needs {", ".join(needed)}')


def check_one_data_set(origins) -> None:
    """
    Refuse bags of different parameter sets; warn about different software versions.

    ``origins``: (file, jaw_rig metadata) per bag.  Bags of the ``experiment`` executable
    carry their virtual subject's own parameter hash, so only bags without a
    ``jaw_experiment`` record are held to one hash.
    """
    hashes, versions = {}, {}
    for f, rig, experiment in origins:
        if not experiment and rig.get('parameter_hash'):
            hashes.setdefault(rig['parameter_hash'], f)
        if rig.get('software_version'):
            versions.setdefault(rig['software_version'], f)
    if len(hashes) > 1:
        (h1, f1), (h2, f2) = list(hashes.items())[:2]
        raise BagError(f'the bags mix parameter sets: {f1} has parameter hash {h1}, {f2} has '
                       f'{h2}; give the bags of one parameter set (one folder each)')
    if len(versions) > 1:
        (v1, f1), (v2, f2) = list(versions.items())[:2]
        warnings.warn(f'the bags come from different software versions: {f1} from {v1!r}, '
                      f'{f2} from {v2!r}; read together', MixedBagsWarning, stacklevel=3)


def read_trials(path):
    """Trials of one bag or a folder of bags (list of diagnosis.dataset.TrialRecord)."""
    # diagnosis builds on analysis, not back
    from ..diagnosis.dataset import TrialRecord, calibration_from_metadata, fixture_from_metadata
    trials, origins = [], []
    for f in bag_files(path):
        raw = read_raw(f, topics=NEEDED + (TOPIC_CONDITION, TOPIC_SENSOR_BLOCK))
        missing_topics(f, raw)
        meta = raw['metadata']
        origins.append((f, meta.get(fmt.METADATA_RIG, {}), fmt.METADATA_EXPERIMENT in meta))
        s = sensor_samples(raw['topics'])      # full rate: the blocks, else per sample
        conds = [(t, m) for t, m in raw['topics'].get(TOPIC_CONDITION, [])]  # log time
        events = [m for _, m in raw['topics'][TOPIC_EVENTS]]
        windows = split_trials(((m.event, m.trial_index, m.sample_index) for m in events),
                               int(s.step.max()) if len(s) else 0)
        if not windows:
            raise BagError(f'{f}: no RELEASED event on {TOPIC_EVENTS}: no unloading to analyse')
        subject = meta.get(fmt.METADATA_EXPERIMENT, meta.get(fmt.METADATA_RIG, {})).get(
            'subject', '')
        for w in windows:
            t_rel = w.n_release * fmt.NS_PER_SAMPLE * 1e-9
            c_msg = next((m for t, m in reversed(conds) if t <= t_rel + 1e-12), None)
            try:
                cond = _condition_from(meta, c_msg)
            except BagError as error:
                raise BagError(f'{f}: {error}') from None
            mine = (s.step > w.n_from) & (s.step <= w.n_to)
            if mine.sum() < 10:
                continue
            t_f = (s.step[mine] - w.n_release) * fmt.NS_PER_SAMPLE * 1e-9   # as trials.load
            trials.append(TrialRecord(cond, t_f, s.force_n[mine], s.position_m[mine],
                                      subject=subject, repeat=w.order, source=str(f),
                                      calibration=calibration_from_metadata(meta),
                                      fixture=fixture_from_metadata(meta)))
    check_one_data_set(origins)
    if not trials:
        raise BagError(f'{path}: no complete trial found')
    return trials
