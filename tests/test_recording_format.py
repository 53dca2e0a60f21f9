"""
One recording format: synth, offline (experiment) and rig bags agree byte for byte in kind.

A synthesized bag of a trial read from a rig bag carries the rig's frame ids, a running
sample counter from 0, the same condition (opener force and whether it is pinned), the same
``jaw_rig`` metadata keys, and an IMPACT value that is the bar's velocity at the travel
distance (the rig's value within the velocity filter's error).  The summary's zero-force
search ends at the impact (a short travel rebounds before the force reaches zero).
"""

import math

import numpy as np
import pytest

from jaw_sim_pkg import summary
from jaw_sim_pkg.analysis import bags
from jaw_sim_pkg.diagnosis.bag_writer import write_trial_bag
from jaw_sim_pkg.recording import format as fmt
from jaw_sim_pkg.rig.config import RigConfig
from jaw_sim_pkg.rig.lockstep import EventKind, run_offline
from jaw_sim_pkg.tools import offline_bag


def _rig_bag(path, **values):
    cfg = RigConfig.from_values({'auto_trigger': True, 'realtime': False, 'ramp_rate': 5000,
                                 'topics': list(offline_bag.MEASUREMENT_TOPICS), **values})
    run = run_offline(cfg)
    offline_bag.write(str(path), run, cfg)
    return run


def _first(path, topic):
    return bags.decode(bags.scan(path), [topic])[topic]


@pytest.mark.parametrize('opener', [None, 6.5])
def test_synth_bag_has_the_rig_bag_format(opener, tmp_path):
    values = {} if opener is None else {'opener_force': opener}
    run = _rig_bag(tmp_path / 'rig.mcap', **values)
    (trial,) = bags.read_trials(tmp_path / 'rig.mcap')
    write_trial_bag(tmp_path / 'synth.mcap', trial)
    rig, syn = tmp_path / 'rig.mcap', tmp_path / 'synth.mcap'
    for ch in (fmt.STRAIN_GAUGE, fmt.POSITION, fmt.EVENTS):
        a, b = _first(rig, ch.topic), _first(syn, ch.topic)
        assert {m.header.frame_id for _, m in a} == {m.header.frame_id for _, m in b} \
            == {ch.frame_id}
    for ch in (fmt.STRAIN_GAUGE, fmt.POSITION):
        idx = [m.sample_index for _, m in _first(syn, ch.topic)]
        assert idx == list(range(len(idx)))
    (_, c_rig), = _first(rig, fmt.TRIAL_CONDITION.topic)
    (_, c_syn), = _first(syn, fmt.TRIAL_CONDITION.topic)
    assert fmt.condition_from_fields(c_syn) == fmt.condition_from_fields(c_rig) \
        == trial.condition
    assert c_syn.opener_force_n == c_rig.opener_force_n > 0
    assert c_syn.opener_force_pinned == c_rig.opener_force_pinned == (opener is not None)
    m_rig, m_syn = (bags.scan(p).metadata[fmt.METADATA_RIG] for p in (rig, syn))
    assert set(m_rig) == set(m_syn)
    assert m_syn['opener_force_n'] == m_rig['opener_force_n']
    imp_rig = run.events_of(EventKind.IMPACT)[0].value
    imp_syn = [m.value for _, m in _first(syn, fmt.EVENTS.topic) if m.event == EventKind.IMPACT]
    assert math.isfinite(imp_syn[0])
    assert imp_syn[0] == pytest.approx(imp_rig, rel=0.02)


def test_zero_force_search_ends_at_the_impact(tmp_path):
    _rig_bag(tmp_path / 'short.mcap', initial_force=100, mouth_opening=33.5,
             travel_distance=1.1)
    bag = summary.read_bag(str(tmp_path / 'short.mcap'))
    (s,) = summary.summarize(bag)
    n_imp = [e[2] for e in bag.events if e[0] == 'IMPACT'][0]
    t_imp = (n_imp - [e[2] for e in bag.events if e[0] == 'RELEASED'][0]) * 1e-4
    # on a 1.1 mm travel the bar hits its stop before the bite force falls below 1 %: no
    # zero-force time (the analysis says NaN too), not the rebound after the impact
    assert t_imp > 0 and math.isnan(s.release_to_zero_force_s)
    assert math.isnan(s.travel_at_zero_force_m)
    # the end-stop peak is labelled apart from the hold's peak
    assert s.end_stop_peak_n > 0 and np.isfinite(s.peak_force_n)
    text = summary.report(str(tmp_path / 'short.mcap'), bag)
    assert 'end-stop peak (after impact)' in text and 'peak force of the hold' in text


def test_experiment_bag_holds_one_opener_force(tmp_path):
    """A virtual subject's own Fopeners: the same in the metadata and the message, not pinned."""
    from jaw_sim_pkg.model.parameters import INDEX, defaults
    p = defaults().copy()
    p[INDEX['opener_force']] = 5.025
    cfg = RigConfig.from_values({'auto_trigger': True, 'realtime': False, 'ramp_rate': 5000,
                                 'topics': list(offline_bag.MEASUREMENT_TOPICS)})
    offline_bag.write(str(tmp_path / 'subject.mcap'), run_offline(cfg, params=p), cfg, p)
    (_, c), = _first(tmp_path / 'subject.mcap', fmt.TRIAL_CONDITION.topic)
    meta = bags.scan(tmp_path / 'subject.mcap').metadata
    assert c.opener_force_n == 5.025 and not c.opener_force_pinned
    assert float(meta[fmt.METADATA_RIG]['opener_force_n']) == 5.025
    assert float(meta['trial_condition_1']['opener_force_n']) == 5.025
    # the subject's own opener force stays a model parameter, free for the finder to refit
    (trial,) = bags.read_trials(tmp_path / 'subject.mcap')
    assert trial.condition.opener_force_n is None


def test_trials_of_a_bag_own_their_samples(tmp_path):
    """One splitter: trial 2's pre-release samples start after trial 1's TRIAL_DONE."""
    from jaw_sim_pkg.analysis import trials as T
    run = _rig_bag(tmp_path / 'three.mcap', trials=3)
    done = [e.sample for e in run.events_of(EventKind.TRIAL_DONE)]
    rel = [e.sample for e in run.events_of(EventKind.RELEASED)]
    records = bags.read_trials(tmp_path / 'three.mcap')
    tables = T.load(tmp_path / 'three.mcap')
    assert [r.repeat for r in records] == [1, 2, 3] and len(tables) == 3
    for i, (rec, tab) in enumerate(zip(records, tables)):
        first = rel[i] + round(rec.t_s[0] / 1e-4)
        assert first == (done[i - 1] + 1 if i else 0)          # after the previous trial
        assert rel[i] + round(rec.t_s[-1] / 1e-4) == done[i]   # up to its own TRIAL_DONE
        assert np.array_equal(rec.t_s, tab.t_s) and np.array_equal(rec.force_n, tab.force_n)


def _experiment_bag(path, opener):
    """One bag as ``experiment --via offline`` writes it: subject S01, repeat 2."""
    from jaw_sim_pkg.tools import experiment as E
    cond = RigConfig.from_values({}).condition()
    trial = E.TrialPlan(cond, 1, 2, 7)
    p = E.trial_parameters(E.subject_parameters(5, 1), trial)
    rig_values = {'ramp_rate': 5000, **({} if opener is None else {'opener_force': opener})}
    E.record_offline(E.rig_config(trial, p, rig_values, str(path)), p, str(path),
                     E.experiment_metadata(trial, p, 'offline', 5))


NO_CONDITION_TOPIC = [t for t in offline_bag.MEASUREMENT_TOPICS
                      if t != fmt.TRIAL_CONDITION.topic]


@pytest.mark.parametrize('opener', [None, 6.5])
@pytest.mark.parametrize('writer', ['rig', 'rig, metadata only', 'rig, two trials', 'synth',
                                    'experiment'])
def test_both_readers_decode_a_bag_alike(writer, opener, tmp_path):
    """``analysis.trials.load`` and ``bags.read_trials`` give one condition, opener included."""
    from jaw_sim_pkg.analysis import trials as T
    path = tmp_path / 'bag.mcap'
    values = {} if opener is None else {'opener_force': opener}
    if writer == 'rig':
        _rig_bag(path, **values)
    elif writer == 'rig, metadata only':         # no /rig/trial_condition: jaw_rig only
        _rig_bag(path, topics=NO_CONDITION_TOPIC, **values)
    elif writer == 'rig, two trials':
        _rig_bag(path, trials=2, **values)
    elif writer == 'synth':
        _rig_bag(tmp_path / 'rig.mcap', **values)
        write_trial_bag(path, bags.read_trials(tmp_path / 'rig.mcap')[0])
    else:
        _experiment_bag(path, opener)
    records, tables = bags.read_trials(path), T.load(path)
    assert len(records) == len(tables) == (2 if writer == 'rig, two trials' else 1)
    for rec, tab in zip(records, tables):
        assert rec.condition.opener_force_n == tab.condition.opener_force_n == opener
        assert rec.condition == tab.condition
        assert (rec.subject, rec.repeat) == (tab.subject, tab.repeat)
        assert np.array_equal(rec.t_s, tab.t_s) and np.array_equal(rec.force_n, tab.force_n)
    if writer == 'experiment':
        assert (tables[0].subject, tables[0].repeat) == ('S01', 2)


def test_one_condition_lookup_prefers_the_message_then_the_trials_record():
    """Without a message, trial i's own metadata record comes before the bag's jaw_rig."""
    from jaw_sim_pkg.recording.trials import condition_of
    rig = {'initial_force_n': '100.0', 'mouth_opening_m': '0.0335',
           'travel_distance_m': '0.0037', 'opener_force_n': '5.1',
           'opener_force_pinned': 'False', 'free_jaw': 'False'}
    meta = {fmt.METADATA_RIG: rig,
            fmt.METADATA_TRIAL_CONDITION.format(2): {**rig, 'initial_force_n': '40.0',
                                                     'opener_force_n': '6.5',
                                                     'opener_force_pinned': 'True'}}
    assert condition_of(meta, None, 1).opener_force_n is None
    second = condition_of(meta, None, 2)
    assert (second.fstart_n, second.opener_force_n) == (40.0, 6.5)
    with pytest.raises(bags.BagError, match='no trial condition'):
        condition_of({}, None, 1)
