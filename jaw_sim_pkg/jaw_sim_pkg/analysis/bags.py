"""
Read rig bags (MCAP, rosbag2 layout) into trials aligned to the release, without ROS.

The bag code itself lives in ``recording`` (``mcap_scan`` walks a file, ``decode`` decodes
with the bag's own schemas); this module keeps the names analysis and the mismatch finder
use.  ``read_trials`` gives the mismatch finder the trials of bags as
``recording.trials.records`` splits them (the one splitter and condition lookup, which
``analysis.trials.load`` uses too): each starts at a RELEASED event, its samples after the
previous trial's end, so the pre-release hold and ramp are kept (t < 0).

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
from ..recording.trials import TrialRecord, records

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


def read_trials(path) -> list[TrialRecord]:
    """Trials of one bag or a folder of bags (``recording.trials.records`` of each)."""
    trials, origins = [], []
    for f in bag_files(path):
        raw = read_raw(f, topics=NEEDED + (TOPIC_CONDITION, TOPIC_SENSOR_BLOCK))
        missing_topics(f, raw)
        meta = raw['metadata']
        origins.append((f, meta.get(fmt.METADATA_RIG, {}), fmt.METADATA_EXPERIMENT in meta))
        trials.extend(records(f, raw['topics'], meta, raw['truncated']))
    check_one_data_set(origins)
    if not trials:
        raise BagError(f'{path}: no complete trial found')
    return trials
