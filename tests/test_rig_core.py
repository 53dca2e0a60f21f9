"""
The rig's core without ROS: config, subject, device, lockstep vs model.simulate.

The lockstep couples the jaw (static equilibria while held, model forward dynamics after the
release) with the device's block linearization of Fresistance; model.simulate uses the exact
device model inside the integrator.  The differences asserted here are the ones stated in the
rig's report.
"""

import dataclasses

import numpy as np
import pytest

from jaw_sim_pkg import model
from jaw_sim_pkg.model import layout as L
from jaw_sim_pkg.model.equilibrium import static_state
from jaw_sim_pkg.rig import config as rc
from jaw_sim_pkg.rig import lockstep as ls
from jaw_sim_pkg.rig.device_model import (CommandRejected, DeviceParams, ResistanceModel,
                                          SolenoidMachine)
from jaw_sim_pkg.rig.subject import Phase, Subject

F = L.CH['f_output_n']
X = L.CH['lower_bar_position_m']


def cfg(**values):
    return rc.RigConfig.from_values({'realtime': False, **values})


@pytest.fixture(scope='module')
def auto_run():
    c = cfg(initial_force=100, auto_trigger=True)
    return c, ls.run_offline(c)


@pytest.fixture(scope='module')
def simulated(auto_run):
    c, _ = auto_run
    # the same internal step as the rig: this compares the device coupling, not the steps
    return model.simulate(c.condition(), n_sub=rc.RIG_N_SUB)


def _released_part(run):
    rel = run.events_of(ls.EventKind.RELEASED)[0]
    m = run.jaw_sample >= rel.sample
    return rel, run.jaw[m]


# --- config ------------------------------------------------------------------------------
def test_config_units_and_integer_force():
    c = rc.RigConfig.from_values({'initial_force': 100, 'mouth_opening': 30.5,
                                  'travel_distance': 2.4})
    assert c.initial_force_n == 100.0 and isinstance(c.initial_force_n, float)
    assert c.mouth_opening_m == pytest.approx(0.0305)
    assert c.travel_m == pytest.approx(0.0024)
    assert c.decimation == 1 and c.state_decimation == 10
    assert rc.RigConfig.from_values({'sample_rate_hz': 2500}).decimation == 4


@pytest.mark.parametrize('values, words', [
    ({'initial_force': 700}, ['initial_force = 700 N', 'closers', 'allowed range']),
    ({'initial_force': 5}, ['initial_force = 5 N', 'passive', 'allowed range']),
    ({'mouth_opening': 50}, ['mouth_opening = 50 mm', '20-38 mm']),
    ({'travel_distance': 0.1}, ['travel_distance = 0.1 mm', '0.2-12 mm']),
    ({'sample_rate_hz': 3000}, ['sample_rate_hz = 3000 Hz', '10000/k']),
    ({'opener_force': 100}, ['opener_force = 100 N', '0.5-40 N']),
    ({'initial_force': 'x'}, ["initial_force = 'x'", 'not a number']),
    ({'trials': 0}, ['trials = 0', '1-1000000']),
    ({'no_such': 1}, ['unknown parameter no_such']),
])
def test_config_rejections_are_one_sentence(values, words):
    with pytest.raises(rc.ConfigError) as err:
        rc.RigConfig.from_values(values)
    text = str(err.value)
    assert '\n' not in text and text.endswith('.') and text.count('. ') == 0, text
    for w in words:
        assert w in text, text


def test_capacity_bound_is_the_models():
    p = model.defaults()
    cap = model.equilibrium.closer_capacity_n(p, 0.0335)
    rc.RigConfig.from_values({'initial_force': cap - 0.5})
    with pytest.raises(rc.ConfigError, match='beyond what the closers can give'):
        rc.RigConfig.from_values({'initial_force': cap + 0.5})


# --- subject -----------------------------------------------------------------------------
def test_subject_ramps_through_exact_static_equilibria():
    p = model.defaults()
    cond = model.Condition(100.0, 0.0335, 0.0037)
    s = Subject(p, cond, ramp_rate_n_s=500.0)
    forces, phase, k = [], Phase.LOADING, 0
    while phase == Phase.LOADING:
        k += 1
        f, phase = s.force(Phase.LOADING, k, k * 1e-4)
        forces.append(f)
    assert forces[-1] == 100.0 and np.all(np.diff(forces) > 0)
    assert forces[0] == pytest.approx(s.f_rest_n + 500.0 * 1e-4)
    # at Fstart the state is exactly the model's static bite
    y, aux = s.static(100.0)
    y0, aux0 = static_state(p, cond)
    assert np.array_equal(y, y0) and np.array_equal(aux, aux0)
    # below it: the exact static bite at that force, expressed in the Fstart frame
    y, aux = s.static(60.0)
    y60, aux60 = static_state(p, dataclasses.replace(cond, fstart_n=60.0))
    assert aux[L.CLOSER_RECRUITMENT] == aux60[L.CLOSER_RECRUITMENT] < aux0[L.CLOSER_RECRUITMENT]
    assert y[L.CLOSER_FIBRE_LENGTH] == y60[L.CLOSER_FIBRE_LENGTH]
    obs, dy = np.empty(L.N_CHANNELS), np.empty(L.N_STATE)
    model.dynamics.evaluate(0.0, y, p, aux, dy, obs)
    assert obs[F] == pytest.approx(60.0, rel=1e-12)
    assert np.max(np.abs(dy[[L.CLOSER_FIBRE_VELOCITY, L.OPENER_FIBRE_VELOCITY]])) < 1e-6


def test_tremor_is_seeded_and_off_by_default():
    p = model.defaults()
    cond = model.Condition(100.0, 0.0335, 0.0037)
    assert Subject(p, cond, 500.0).tremor_n(0.123) == 0.0
    a = Subject(p, cond, 500.0, tremor_rms_n=1.0, seed=3)
    b = Subject(p, cond, 500.0, tremor_rms_n=1.0, seed=3)
    c = Subject(p, cond, 500.0, tremor_rms_n=1.0, seed=4)
    t = np.arange(0, 2.0, 1e-3)
    ta = np.array([a.tremor_n(x) for x in t])
    assert np.array_equal(ta, [b.tremor_n(x) for x in t])
    assert not np.array_equal(ta, [c.tremor_n(x) for x in t])
    assert np.sqrt(np.mean(ta ** 2)) == pytest.approx(1.0, rel=0.3)


# --- device ------------------------------------------------------------------------------
def test_solenoid_state_machine_rejections():
    s = SolenoidMachine()
    with pytest.raises(CommandRejected, match='no trial'):
        s.arm(50.0)
    s.state = s.state.__class__.HOLDING
    with pytest.raises(CommandRejected, match='positive'):
        s.arm(-1.0)
    s.arm(50.0)
    assert s.triggers(50.0) and not s.triggers(49.9)
    s.state = s.state.__class__.RELEASED
    with pytest.raises(CommandRejected, match='already released'):
        s.arm(50.0)
    with pytest.raises(CommandRejected, match='already released'):
        s.check_release()


def test_linearization_carries_the_exact_impulse():
    """
    The block's line in time has the exact device's impulse and first moment; on the end
    stop its slope in x is the exact one at the predicted mid-block position."""
    dp = DeviceParams.from_vector(model.defaults())
    res = ResistanceModel(dp, 100.0, 0.0037)
    h = 1e-4
    for t, x, v in ((0.0, 0.0, 0.0), (0.004, 0.002, 0.2), (0.0152, 0.0038, 0.3)):
        lin = res.linearize(t, x, v, h)
        x_mid = x + 0.5 * v * h
        assert lin.x0_m == x_mid and lin.t0_s == pytest.approx(t + 0.5 * h)
        ts = np.linspace(t, t + h, 20001)
        exact = np.array([res.total(ti, x_mid, v) for ti in ts])
        line = lin.f0_n + lin.dfdt_n_s * (ts - lin.t0_s)
        assert np.trapezoid(line, ts) == pytest.approx(np.trapezoid(exact, ts), rel=1e-6)
        assert (np.trapezoid(line * (ts - t), ts)
                == pytest.approx(np.trapezoid(exact * (ts - t), ts), rel=1e-5))
        dx = 1e-7
        slope = (res.total(t + 0.5 * h, x_mid + dx, v) - res.total(t + 0.5 * h, x_mid - dx, v))
        assert lin.dfdx_n_m == pytest.approx(slope / (2 * dx), rel=1e-3, abs=1.0)


# --- lockstep --------------------------------------------------------------------------------
def test_auto_trigger_trial_sequence(auto_run):
    c, run = auto_run
    kinds = [e.kind for e in run.events]
    assert kinds == [ls.EventKind.LOADING, ls.EventKind.ARMED, ls.EventKind.RELEASED,
                     ls.EventKind.IMPACT, ls.EventKind.TRIAL_DONE]
    rel = run.events_of(ls.EventKind.RELEASED)[0]
    # the first sensor sample at or above the threshold released, at that sample
    k = np.searchsorted(run.sample, rel.sample)
    assert run.force_n[k] >= 100.0 * (1 - 1e-12) and np.all(run.force_n[:k] < 100.0)
    # noise off: the sensors read the model exactly, every sample, contiguous counters
    assert np.array_equal(run.sample, run.jaw_sample)
    assert np.array_equal(run.force_n, run.jaw[:, F])
    assert np.array_equal(run.position_m, run.jaw[:, X])
    assert np.array_equal(run.counter, np.arange(len(run.counter)))
    assert np.array_equal(run.sample, np.arange(len(run.sample)))


def test_offline_run_is_deterministic(auto_run):
    c, run = auto_run
    again = ls.run_offline(c)
    assert np.array_equal(run.force_n, again.force_n)
    assert np.array_equal(run.jaw, again.jaw, equal_nan=True)   # NaN: linearized components
    assert run.events == again.events


def _per_sample(sim, dev):
    """Make a simulator and a device endpoint take their held samples one by one."""
    js = sim.sim
    compiled = js.advance
    js.advance = lambda n: compiled(n) if js.phase == Phase.RELEASED else js._advance_static(n)
    dev._process_held = dev._process


@pytest.mark.parametrize('values', [
    dict(auto_trigger=True, ramp_rate=2000, noise=True, trials=2, seed=4),
    dict(auto_trigger=True, ramp_rate=3000, noise=True, tremor=1.5, sample_rate_hz=5000),
    dict(ramp_rate=4000, initial_force=60, mouth_opening=24.5, travel_distance=1.1)])
def test_compiled_held_blocks_equal_the_per_sample_path(values):
    """
    The held blocks in one compiled call each (the subject's bites, static states and
    channels; the device's sensors, noise draws and trigger) give bitwise the blocks,
    replies and sensor samples of the per-sample Python path, rollbacks, trial starts and
    the relaxation between trials included.
    """
    c = cfg(**values)
    fast = (ls.SimulatorEndpoint(c), ls.DeviceEndpoint(c))
    slow = (ls.SimulatorEndpoint(c), ls.DeviceEndpoint(c))
    _per_sample(*slow)
    bars = [ep.first_block() for ep, _ in (fast, slow)]
    blocks = 0
    while bars[0] is not None:
        assert bars[1] is not None
        for name in ('x_m', 'v_m_s', 'f_n', 'xm_m', 'vm_m_s', 'phase'):
            assert np.array_equal(getattr(bars[0], name), getattr(bars[1], name)), name
        if blocks == 40 and 'ramp_rate' in values and not values.get('auto_trigger'):
            for _, dev in (fast, slow):      # a manual release inside the ramp
                dev.release()
        replies = [dev.on_bar_state(bar) for (_, dev), bar in zip((fast, slow), bars)]
        (r0, o0), (r1, o1) = replies
        assert r0 == r1
        assert o0.events == o1.events
        for name in ('sample', 'counter', 'force_n', 'bridge_mv_v', 'position_m',
                     'resistance', 'holding'):
            assert np.array_equal(getattr(o0, name), getattr(o1, name)), name
        bars = [sim.on_resistance(r)[1] for (sim, _), (r, _) in zip((fast, slow), replies)]
        blocks += 1
    assert bars[1] is None and blocks > 100


def test_lockstep_vs_exact_device_simulate(auto_run, simulated):
    """
    Stated difference (1-step blocks after the release): before the impact < 0.02 N and
    < 0.1 um; on the end stop < 2 N (of a ~140 N peak) and < 1 um; impact time within
    0.01 ms, impact velocity within 0.1 %."""
    c, run = auto_run
    tr = simulated
    rel, after = _released_part(run)
    sel = tr.t >= -1e-12
    k = min(len(after), int(sel.sum()))
    df = np.abs(after[:k, F] - tr['f_output_n'][sel][:k])
    dx = np.abs(after[:k, X] - tr['lower_bar_position_m'][sel][:k])
    n_imp = int(tr.impact_time_s / 1e-4)
    assert df[:n_imp].max() < 0.02
    assert dx[:n_imp].max() < 1e-7
    assert df.max() < 2.0
    assert dx.max() < 1e-6
    imp = run.events_of(ls.EventKind.IMPACT)[0]
    assert imp.value == pytest.approx(tr.impact_velocity_m_s, rel=1e-3)
    t_imp_rig = float(imp.detail.split(' at ')[1].split()[0]) * 1e-3
    assert t_imp_rig == pytest.approx(tr.impact_time_s, abs=1e-5)
    # the state at the release sample is the model's static bite, exactly
    y0, _ = static_state(model.defaults(), c.condition())
    assert run.jaw[run.jaw_sample == rel.sample][0, F] == tr['f_output_n'][0]


def test_one_millisecond_blocks_after_release_would_be_far_off(simulated):
    """
    Why released_block_steps defaults to 1: with 1 ms blocks the linearized magnet decay
    and end-stop contact are off by tens of newtons."""
    c = cfg(initial_force=100, auto_trigger=True, released_block_steps=10)
    run = ls.run_offline(c)
    _, after = _released_part(run)
    sel = simulated.t >= -1e-12
    k = min(len(after), int(sel.sum()))
    assert np.abs(after[:k, F] - simulated['f_output_n'][sel][:k]).max() > 20.0


def test_threshold_inside_a_block_rolls_back_to_that_sample():
    c = cfg(initial_force=100, block_steps=10)
    run = ls.run_offline(c, commands=[(0, 'arm', 60.0)])
    rel = run.events_of(ls.EventKind.RELEASED)[0]
    assert rel.by_service is False and run.events_of(ls.EventKind.ARMED)[0].by_service
    k = np.searchsorted(run.sample, rel.sample)
    assert run.force_n[k] >= 60.0 > run.force_n[k - 1]
    assert rel.sample % 10 != 0          # not on a block boundary: a rollback happened
    assert np.array_equal(run.sample, np.arange(len(run.sample)))
    # the samples up to the release are those of the unreleased ramp
    ramp = ls.run_offline(c, max_blocks=rel.sample // 10 + 3)
    assert np.array_equal(run.force_n[:k + 1], ramp.force_n[:k + 1])


def test_manual_release_and_commands_from_events():
    c = cfg(initial_force=80)
    run = ls.run_offline(c, commands=[(500, 'release', None)])
    rel = run.events_of(ls.EventKind.RELEASED)[0]
    assert rel.sample == 500 and rel.by_service
    assert ls.commands_from_events(run.events) == [(500, 'release', None)]
    again = ls.run_offline(c, commands=ls.commands_from_events(run.events))
    assert np.array_equal(run.force_n, again.force_n)


def test_arming_before_the_trial_starts_holds_for_it():
    c = cfg(initial_force=80)
    dev = ls.DeviceEndpoint(c)
    assert 'armed for trial 1' in dev.arm(70.0)
    run = ls.run_offline(c, commands=[(-1, 'arm', 70.0)])
    rel = run.events_of(ls.EventKind.RELEASED)[0]
    k = np.searchsorted(run.sample, rel.sample)
    assert run.force_n[k] >= 70.0 > run.force_n[k - 1]
    done = ls.DeviceEndpoint(cfg(initial_force=80, autostart=False))
    with pytest.raises(CommandRejected, match='start one'):
        done.arm(70.0)


def test_two_trials_relax_between():
    c = cfg(initial_force=60, auto_trigger=True, trials=2)
    run = ls.run_offline(c)
    done = run.events_of(ls.EventKind.TRIAL_DONE)
    assert [e.trial_index for e in done] == [1, 2]
    assert Phase.RELAX in set(run.jaw_phase.tolist())
    rel = run.events_of(ls.EventKind.RELEASED)
    assert len(rel) == 2 and rel[1].sample > done[0].sample


def test_noise_is_seeded_and_off_means_exact():
    base = dict(initial_force=60, auto_trigger=True)
    a = ls.run_offline(cfg(noise=True, seed=1, **base))
    b = ls.run_offline(cfg(noise=True, seed=1, **base))
    d = ls.run_offline(cfg(noise=True, seed=2, **base))
    assert np.array_equal(a.force_n, b.force_n) and np.array_equal(a.position_m, b.position_m)
    n = min(len(a.force_n), len(d.force_n))
    assert not np.array_equal(a.force_n[:n], d.force_n[:n])
    hold = a.jaw_phase == Phase.LOADING
    err = a.force_n[hold] - a.jaw[hold, F]
    assert 0.05 < np.std(err[200:]) < 0.5           # gauge noise 0.2 N (and the low-pass)
    q = 1e-6                                         # position resolution 0.001 mm
    assert np.allclose(a.position_m / q, np.round(a.position_m / q), atol=1e-6)


def test_sample_rate_decimates_sensors():
    run = ls.run_offline(cfg(initial_force=60, auto_trigger=True, sample_rate_hz=2500))
    # 10 kHz physics, 2.5 kHz sensors: every 4th sample, none skipped, none doubled
    assert np.all(np.diff(run.sample) == 4)
    assert run.sample[0] % 4 == 0
    assert np.array_equal(run.counter, np.arange(len(run.counter)))
