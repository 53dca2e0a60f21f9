"""
Plug-in hooks that see the state, the sensors and the hold (issue 12).

The state hook is compiled into the scalar kernel and changes the simulated signals as its
physics says; it acts in the hold too; the sensor hook transforms the recordings; synthesis
gives each trial its own generator, the finder's prediction the condition means; synthesis
and prediction are one computation (the truth is the prediction's optimum); every bad hook is
refused with one line before any fit.
"""

import dataclasses
import math
import textwrap

import numba
import numpy as np
import pytest

import _cli as cli
from jaw_sim_pkg.diagnosis import predict as predict_mod, refit
from jaw_sim_pkg.diagnosis.dataset import PRE_S, group
from jaw_sim_pkg.diagnosis.predict import predict
from jaw_sim_pkg.diagnosis.synth import Protocol, synthesize
from jaw_sim_pkg.mechanisms import LIBRARY, PluginError, load_plugin
from jaw_sim_pkg.mechanisms.hooks import (DRAWS, DRAWS_SEED, apply_sensors, batch_state_hook,
                                          is_stochastic)
from jaw_sim_pkg.mechanisms.base import fill_tables, table_times
from jaw_sim_pkg.model import Condition
from jaw_sim_pkg.model.parameters import INDEX, defaults
from jaw_sim_pkg.model.simulate import simulate_batch

pytestmark = pytest.mark.timeout(900)

EXAMPLES = cli.ROOT / 'examples'
COND = Condition(100.0, 0.0335, 0.0037)
NOISE_FREE = Protocol(fstarts_n=(40.0, 100.0), mouth_openings_m=(0.0245, 0.0335),
                      travels_m=(0.0037,), subjects=1, repeats=2, noise=False,
                      subject_spread=False, calibration_repeats=0)


def _example(name):
    return load_plugin(EXAMPLES / f'{name}.py')


def _run(mech, values, conds=(COND,), **kw):
    hook, q = batch_state_hook([mech], values, list(conds))
    return simulate_batch(list(conds), defaults(), state_hook=hook, hook_q=q, n_sub=2, **kw)


@numba.njit
def _constant_force(t_s, y, m, q, out):
    if t_s > 0.0:
        out[0] = q[0]


def test_a_state_hook_force_is_the_same_force_as_a_table():
    """The hooked kernel integrates what the plain one does: a constant force both ways."""
    tab = np.full(table_times().size, 3.0)
    plain = simulate_batch([COND], n_sub=2,
                           aux_hooks=[lambda aux: fill_tables(aux, {'force_n': tab})])[0]
    hooked = simulate_batch([COND], n_sub=2, state_hook=_constant_force,
                            hook_q=np.array([[3.0]]))[0]
    assert hooked.data.shape == plain.data.shape
    # the hold is integrated with a hook (an exact equilibrium: rounding only); per channel,
    # relative to its scale
    scale = 1.0 + np.max(np.abs(plain.data), axis=0)
    assert np.max(np.abs(hooked.data - plain.data) / scale) < 1e-9
    assert hooked.impact_velocity_m_s == pytest.approx(plain.impact_velocity_m_s, abs=1e-9)


def test_the_simd_kernel_falls_back_to_the_scalar_one_for_a_hook():
    q = np.array([[3.0], [1.0]])
    conds = [COND, Condition(40.0, 0.0245, 0.0037)]
    a = simulate_batch(conds, state_hook=_constant_force, hook_q=q, kernel='simd')
    b = simulate_batch(conds, state_hook=_constant_force, hook_q=q, kernel='scalar')
    for x, y in zip(a, b):
        assert np.array_equal(x.data, y.data)


def test_viscous_hinge_friction_brakes_the_bar_by_c_times_its_velocity():
    mech = _example('hinge_viscous_friction')
    c = 30.0
    free = _run(mech, {'hinge_damping_n_s_m': 0.0})[0]
    tr = _run(mech, {'hinge_damping_n_s_m': c})[0]
    assert tr.impact_velocity_m_s < free.impact_velocity_m_s - 0.01
    # the bar's momentum balance with the hinge's force: m dv/dt = Fout - Fres - c v
    t, v = tr.t, tr['lower_bar_velocity_m_s']
    moving = (t > 1e-3) & (t < tr.impact_time_s - 1e-3)
    dvdt = np.gradient(v, t)
    m_bar = defaults()[INDEX['lower_bar_mass']]
    rhs = (tr['f_output_n'] - tr['f_resistance_n'] - c * v) / m_bar
    err = np.abs(dvdt - rhs)[moving]
    assert np.median(err) < 0.02 * np.median(np.abs(c * v / m_bar)[moving]), np.median(err)


def test_the_stretch_reflex_follows_the_openers_actual_stretch():
    mech = _example('opener_stretch_reflex')
    g = 0.8
    tr = _run(mech, {'opener_stretch_gain_per_mm': g})[0]
    r0 = tr.recruitment[1]
    released = tr.t > 0.0
    stretch_mm = np.maximum(
        (tr['opener_fibre_length_m'] - tr['opener_fibre_length_m'][0]) * 1e3, 0.0)
    expect = r0 * (1.0 + g * stretch_mm)
    assert np.max(stretch_mm[released]) > 0.5          # the openers are stretched
    assert np.allclose(tr['opener_recruitment'][released], expect[released], rtol=1e-12)


def test_tremor_acts_during_the_hold_and_the_held_state_is_what_it_makes():
    mech = _example('physiological_tremor')
    vals = {'tremor_force_n': 2.0}
    q_mean = mech.hook_values(vals, COND)
    q_trial = mech.hook_values(vals, COND, 0, np.random.default_rng(1))
    assert q_mean[2] == 0.0 and q_trial[2] == 2.0      # the finder's mean has no hold part
    hook, _ = batch_state_hook([mech], vals, [COND])
    tr = simulate_batch([COND], static_s=0.02, n_sub=2, state_hook=hook,
                        hook_q=q_trial[None, :])[0]
    still = simulate_batch([COND], static_s=0.02, n_sub=2, state_hook=hook,
                           hook_q=q_mean[None, :])[0]
    hold = tr.t < 0.0
    # while held, the bite force follows the tremor force (opening positive: it unloads the
    # teeth), shared between the suspension and the muscles the mandible's movement stretches
    t = tr.t[hold]
    w = np.clip((t + 0.009) / 0.003, 0.0, 1.0)
    force = w * 2.0 * np.sin(2.0 * np.pi * 10.0 * t + q_trial[3])
    change = tr['f_output_n'][hold] - COND.fstart_n
    assert np.ptp(force) > 0.3
    assert np.corrcoef(change, -force)[0, 1] > 0.9
    assert 0.2 < np.ptp(change) / np.ptp(force) < 1.5
    assert np.ptp(still['f_output_n'][hold]) < 1e-6     # the mean one is still
    # the release starts from the state the tremor left
    i0 = np.searchsorted(tr.t, 0.0)
    assert abs(tr['mandible_position_m'][i0] - still['mandible_position_m'][i0]) > 1e-8


def test_each_trial_gets_its_own_generator_seeded_from_the_set():
    mech = _example('physiological_tremor')
    vals = {'tremor_force_n': 2.0}
    _, q1 = batch_state_hook([mech], vals, [COND] * 3, seed=4)
    _, q2 = batch_state_hook([mech], vals, [COND] * 3, seed=4)
    _, q3 = batch_state_hook([mech], vals, [COND] * 3, seed=5)
    _, qm = batch_state_hook([mech], vals, [COND] * 3)
    assert np.array_equal(q1, q2)                       # reproducible
    assert len(set(q1[:, 3])) == 3                      # one phase per trial
    assert not np.array_equal(q1[:, 3], q3[:, 3])       # another set, other phases
    assert np.all(qm[:, 2:] == 0.0)                     # the finder: condition means


def test_gauge_drift_scales_the_recorded_force_only():
    mech = _example('strain_gauge_drift')
    trials, ans = synthesize(mech.name, 2, 0.5, NOISE_FREE, mech)
    null, _ = synthesize('none', 2, 0.5, NOISE_FREE)
    rate = ans['hidden_parameters']['gauge_drift_per_s']
    key = lambda r: r.condition.label        # noqa: E731
    for a, b in zip(sorted(trials, key=key), sorted(null, key=key)):
        assert np.array_equal(a.position_m, b.position_m)
        gain = 1.0 + rate * np.clip(a.t_s, 0.0, None)
        assert np.allclose(a.force_n, b.force_n * gain, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize('name', ['hinge_viscous_friction', 'opener_stretch_reflex',
                                  'physiological_tremor', 'strain_gauge_drift'])
def test_synthesis_and_prediction_agree_on_the_hook(name):
    """Noise-free: the finder's prediction at the hidden values is the set (no bias)."""
    mech = _example(name)
    if name == 'physiological_tremor':
        # the finder predicts condition means; a set without the random hold part is one
        mech.hook_values = lambda values, condition, trial=None, rng=None: type(
            mech).hook_values(mech, values, condition)
    trials, answer = synthesize(name, 3, 0.8, NOISE_FREE, mech)
    data = group(trials)
    hidden = answer['hidden_parameters']
    prob = refit.Problem(data, [mech], defaults())
    r = prob.residuals(prob.start_unit(hidden))[:prob.n_data]
    off = {k: 0.0 for k in hidden}
    r_off = prob.residuals(prob.start_unit(off))[:prob.n_data]
    # within half a noise floor everywhere at the truth, far outside it with the effect off
    assert np.max(np.abs(r)) < 0.5, np.max(np.abs(r))
    assert np.max(np.abs(r_off)) > 5.0, np.max(np.abs(r_off))


# --- per-trial randomness: the finder predicts the expectation over trials ----------------

def _subject(trials):
    return [cd for cd in group(trials) if cd.fixture is None]


def test_a_mechanism_without_randomness_is_predicted_from_one_trial_per_condition():
    """Not stochastic: one trial per condition, trial and rng None, held 5 ms (bit for bit)."""
    for m in list(LIBRARY.values()) + [_example(n) for n in (
            'hinge_viscous_friction', 'opener_stretch_reflex', 'strain_gauge_drift')]:
        assert not is_stochastic(m, m.defaults(), COND), m.name
    mech = _example('hinge_viscous_friction')
    vals = {'hinge_damping_n_s_m': 20.0}
    data = _subject(synthesize('none', 2, 0.5, NOISE_FREE)[0])
    got = predict(data, defaults(), mech, vals)
    # the one trial per condition, by hand
    p = mech.apply(defaults(), vals)
    conds = predict_mod.release_conditions(data, p)
    hook, q = batch_state_hook([mech], vals, conds)
    dt = float(data[0].t_s[1] - data[0].t_s[0])
    sims = simulate_batch(conds, np.repeat(p[None, :], len(conds), axis=0),
                          static_s=PRE_S + 2e-3, t_max_s=max(cd.t_s[-1] for cd in data) + 1e-3,
                          after_impact_s=predict_mod.AFTER_IMPACT_S, n_sub=predict_mod.PREDICT_N_SUB,
                          kernel=predict_mod.finder_kernel(), state_hook=hook, hook_q=q)
    for cd, tr, row in zip(data, sims, got):
        f = tr['f_output_n'].copy()
        f[tr.t < 0.0] = predict_mod.true_force(cd.hold_force(tr.t[tr.t < 0.0]), p)
        f, x = predict_mod.sensor_view(tr.t, f, tr['lower_bar_position_m'], p, dt)
        f, x = apply_sensors([mech], vals, cd.condition, tr.t, f, x)
        assert np.array_equal(row.force_n, np.interp(cd.t_s, tr.t, f))
        assert np.array_equal(row.position_m, np.interp(cd.t_s, tr.t, x))


def test_a_mechanism_drawing_from_its_generator_is_stochastic_unless_it_says_otherwise():
    mech = _example('physiological_tremor')
    assert is_stochastic(mech, mech.defaults(), COND)       # it draws a hold phase
    mech.stochastic = False
    assert not is_stochastic(mech, mech.defaults(), COND)
    hinge = _example('hinge_viscous_friction')
    hinge.stochastic = True
    assert is_stochastic(hinge, hinge.defaults(), COND)


def test_the_finder_predicts_a_stochastic_mechanism_as_the_mean_of_synthesis_trials():
    """
    The finder's expectation is the mean of DRAWS trials through synthesis's own hooks.

    A noise-free set of DRAWS repeats with the finder's seed holds the finder's draws: from
    the same bite, prediction and data mean agree to rounding (one code path); two
    predictions are identical (common random numbers).
    """
    mech = _example('physiological_tremor')
    vals = {'tremor_force_n': 2.5}
    prot = dataclasses.replace(NOISE_FREE, fstarts_n=(40.0, 100.0), mouth_openings_m=(0.0335,),
                               repeats=DRAWS)
    data = _subject(synthesize(mech.name, DRAWS_SEED, 0.5, prot, mech, settings=vals)[0])
    bite = [dataclasses.replace(cd, hold_line=(cd.condition.fstart_n, 0.0)) for cd in data]
    pr = predict(bite, defaults(), mech, vals)
    again = predict(bite, defaults(), mech, vals)
    for cd, row, row2 in zip(data, pr, again):
        moving = cd.t_s >= 0.0
        assert np.array_equal(row.position_m, row2.position_m)
        assert np.ptp(cd.position_m[:, moving], axis=0).max() > 1e-6    # the trials differ
        for s, tol in (('force_n', 1e-9), ('position_m', 1e-12)):
            assert np.max(np.abs(cd.mean(s) - row.signal(s))[moving]) < tol


def test_a_hold_push_moves_the_held_line_but_not_the_movement():
    """
    Why the random hold tremor defeats a finder that reads the bite from the held line.

    The tremor pushes the mandible shut while held (phase -90 degrees): the strain gauge
    reads a bite 2.4 N above the muscles' 40 N, and the reset at the release takes the push
    away, so the movement is that of the muscles' bite.  Released from the held line, the
    prediction is wrong by some 200 um; from the muscles' bite, it is the data.
    """
    class Fixed(type(_example('physiological_tremor'))):
        stochastic = True     # the mean of identical draws: the 10 ms hold of synthesis

        def hook_values(self, values, condition, trial=None, rng=None):
            a = values['tremor_force_n']
            return np.array([a, self.frequency_hz, a, -0.5 * math.pi])

    mech = Fixed()
    vals = {'tremor_force_n': 2.5}
    prot = dataclasses.replace(NOISE_FREE, fstarts_n=(40.0,), mouth_openings_m=(0.0245,))
    cd = _subject(synthesize(mech.name, 1, 0.5, prot, mech, settings=vals)[0])[0]
    assert cd.release_force_n == pytest.approx(40.0 + 0.97 * 2.5, abs=0.1)
    held = predict([cd], defaults(), mech, vals)[0]
    bite = predict([dataclasses.replace(cd, hold_line=(40.0, 0.0))], defaults(), mech, vals)[0]
    moving = cd.t_s >= 0.0
    miss = np.max(np.abs(cd.mean('position_m') - held.position_m)[moving])
    assert miss > 100e-6, miss
    assert np.max(np.abs(cd.mean('position_m') - bite.position_m)[moving]) < 1e-12


class _FixedHoldPush(type(_example('physiological_tremor'))):
    """The tremor with its hold phase fixed at -90 degrees: a deterministic hold push."""

    stochastic = False

    def hook_values(self, values, condition, trial=None, rng=None):
        a = values['tremor_force_n']
        return np.array([a, self.frequency_hz, a, -0.5 * math.pi])


def test_a_deterministic_hold_push_is_released_from_the_muscles_bite():
    """
    The finder releases a condition from the muscles' bite its held line implies.

    The push reads 2.3-2.4 N of bite in the hold that the muscles do not hold.  Released from
    the held line, the prediction misses the movement; with the release offsets the refit
    frees (their prior centred on minus the model's own hold push, within 0.01 N) it is the
    data, and each offset is minus the push.
    """
    mech = _FixedHoldPush()
    vals = {'tremor_force_n': 2.5}
    data = _subject(synthesize(mech.name, 1, 0.5, NOISE_FREE, mech, settings=vals)[0])
    prob = refit.Problem(data, [mech], defaults(), free=())
    assert [prob.free[i].name for i, _ in prob.release] == [
        predict_mod.release_name(cd) for cd in data]
    r_held = prob.residuals(prob.start_unit(vals))[:prob.n_data]
    assert np.max(np.abs(r_held)) > 20.0, np.max(np.abs(r_held))
    f = refit.fit(data, [mech], start=defaults(), free=(), values=vals, budget=10)
    assert np.max(np.abs(np.concatenate(f.blocks))) < 0.5
    assert f.values['tremor_force_n'] == pytest.approx(2.5, abs=0.02)
    for cd in data:
        push = cd.release_force_n - cd.condition.fstart_n
        assert 0.9 * 2.5 < push < 2.5          # the gauge reads most of the push
        assert f.values[predict_mod.release_name(cd)] == pytest.approx(-push, abs=0.02)
    # integrated out: the BIC counts the mechanism's size only, and a deterministic push
    # costs no Occam factor
    assert f.n_free == 1
    assert f.prior_r[-1] == 0.0


def test_release_offsets_only_with_a_hold_effect_and_null_at_zero_amplitude():
    """No offsets for hooks that do not act held; at zero tremor the offsets cost nothing."""
    data = _subject(synthesize('none', 2, 0.5, NOISE_FREE)[0])
    hinge = refit.Problem(data, [_example('hinge_viscous_friction')], defaults(), free=())
    assert hinge.release == [] and hinge.n_prior == 0
    tremor = _example('physiological_tremor')
    prob = refit.Problem(data, [tremor], defaults(), free=())
    assert len(prob.release) == len(data)
    r = prob.residuals(prob.start_unit({'tremor_force_n': 0.0}))
    base = refit.Problem(data, None, defaults(), free=())
    r0 = base.residuals(base.start_unit())
    # the same prediction but for the integrated hold (the hooked kernel integrates 10 ms of
    # the static bite, an equilibrium to the solver's tolerance): within 0.01 floors
    assert np.max(np.abs(r[:prob.n_data] - r0)) < 0.01
    assert np.max(np.abs(r[prob.n_data:])) < 1e-3       # the pushes: the same 1e-7 N
    # with a tremor the offsets' prior widens with its amplitude and its Occam row grows
    at = [prob.residuals(prob.start_unit({'tremor_force_n': a}))[-1] for a in (0.5, 1.0)]
    assert 0.0 < at[0] < at[1]


# --- the finder, given the example's file ---------------------------------------------------

SMALL = Protocol(fstarts_n=(40.0, 100.0), mouth_openings_m=(0.0245, 0.0335),
                 travels_m=(0.0037,), subjects=2, repeats=2)


@pytest.mark.parametrize('name, rel', [('hinge_viscous_friction', 0.15),
                                       ('opener_stretch_reflex', None),
                                       ('strain_gauge_drift', 0.15),
                                       ('physiological_tremor', None)])
def test_the_finder_names_the_hidden_example_given_its_file(name, rel):
    """
    Hidden at magnitude 0.8 in the small protocol, diagnosed with only its file as candidate.

    (The full library beside it, and the library without it, take several minutes per set:
    measured by hand, see examples/README.md.  The stretch reflex's gain comes out at about
    half the hidden one: the baseline's tuned parameters share its effect.)
    """
    from jaw_sim_pkg.diagnosis import explain
    mech = _example(name)
    trials, answer = synthesize(name, 5, 0.8, SMALL, mech)
    d = explain.diagnose(group(trials), [mech])
    assert d.verdict == 'missing_physics' and d.chosen.mechanism.name == name, d.verdict
    if rel is not None:
        size = mech.parameters[0].name
        assert d.chosen.fit.values[size] == pytest.approx(answer['hidden_parameters'][size],
                                                          rel=rel)


# --- bad hooks are refused with one line -----------------------------------------------------

HEAD = '''
import math
import numpy as np
from jaw_sim_pkg.mechanisms.base import Mechanism, MechanismParameter


def hook(t_s, y, m, q, out):
    {hook}


class P(Mechanism):
    name = 'p_hook'
    summary = 'test'
    parameters = (MechanismParameter('p_size', '1', 0.0, 5.0, (1.0, 2.0)),)
    state_hook = staticmethod(hook)
    state_outputs = {outputs}
{extra}
'''

BAD = [
    (dict(outputs="('tongue_force_n',)"), "state_outputs names the unknown output "
     "'tongue_force_n'"),
    (dict(outputs='()'), 'state_hook needs state_outputs'),
    (dict(hook='out[5] = q[0]'), 'state_hook raised IndexError'),
    (dict(hook="raise KeyError('spindle')"), "state_hook raised KeyError: 'spindle'"),
    (dict(hook='out[0] = q[0] * np.inf'), "state_hook output 'mandible_force_n' is NaN or "
     'infinite'),
    (dict(hook='out[1] = q[0]'), "state_hook wrote 'bar_force_n', which state_outputs does "
     'not declare'),
    (dict(hook='out[3] = -q[0]', outputs="('opener_gain',)"), "'opener_gain' = -1.5 is "
     'negative'),
    (dict(hook='out[0] = float(np.format_float_positional(q[0]))'),
     'state_hook does not compile with numba'),
    (dict(extra='    def hook_values(self, values, condition, trial=None, rng=None):\n'
          '        return np.array([np.nan])\n'), 'hook_values returned NaN or infinite'),
    (dict(extra="    stochastic = 'yes'\n"), "stochastic must be True, False or None"),
    (dict(extra="    sensor_in_calibration = 'yes'\n"), "sensor_in_calibration must be True or "
     "False, not 'yes'"),
    (dict(extra='    def hook_values(self, values, condition, trial=None, rng=None):\n'
          '        return np.ones((2, 2))\n'), 'hook_values returned shape (2, 2)'),
    (dict(extra='    def sensor(self, values, condition, t_s, force_n, position_m, trial=None,'
          ' rng=None):\n        return {"hum_n": force_n}\n'), "sensor returned the unknown "
     "key 'hum_n'"),
    (dict(extra='    def sensor(self, values, condition, t_s, force_n, position_m, trial=None,'
          ' rng=None):\n        return {"force_n": force_n[:10]}\n'), "sensor 'force_n' has "
     'shape (10,)'),
    (dict(extra='    def sensor(self, values, condition, t_s, force_n, position_m, trial=None,'
          ' rng=None):\n        return {"force_n": force_n * np.inf}\n'), "sensor 'force_n' has "
     'NaN or infinite'),
    (dict(extra='    def sensor(self, values, condition, t_s, force_n, position_m, trial=None,'
          ' rng=None):\n        raise ValueError("no gauge")\n'), 'sensor raised ValueError: '
     'no gauge'),
]


def _plugin(tmp_path, hook='out[0] = q[0]', outputs="('mandible_force_n',)", extra=''):
    f = tmp_path / 'p_hook.py'
    f.write_text(textwrap.dedent(HEAD).format(hook=hook, outputs=outputs, extra=extra))
    return f


@pytest.mark.parametrize('kwargs, expect', BAD)
def test_a_bad_hook_is_refused_with_one_line_naming_it(tmp_path, kwargs, expect):
    f = _plugin(tmp_path, **kwargs)
    with pytest.raises(PluginError) as err:
        load_plugin(f)
    msg = str(err.value)
    assert expect in msg and str(f) in msg and 'p_hook' in msg and '\n' not in msg, msg


@pytest.mark.parametrize('kwargs, expect', [BAD[2], BAD[7], BAD[12]])
def test_the_command_line_exits_2_on_a_bad_hook(tmp_path, kwargs, expect):
    f = _plugin(tmp_path, **kwargs)
    cli.assert_refused_in_one_line(cli.list_mechanisms(f), expect)


def test_a_good_hook_loads_and_a_plain_python_one_may_opt_out_of_numba(tmp_path):
    f = _plugin(tmp_path, hook='out[0] = float(np.format_float_positional(q[0])) * (t_s > 0)',
                extra='    compile_state_hook = False\n')
    mech = load_plugin(f)
    hook, q = batch_state_hook([mech], {'p_size': 1.5}, [COND])
    tr = simulate_batch([COND], state_hook=hook, hook_q=q)[0]
    ref = simulate_batch([COND], state_hook=_constant_force, hook_q=np.array([[1.5]]))[0]
    # the same force as the compiled hook's, run through the interpreter
    scale = 1.0 + np.max(np.abs(ref.data), axis=0)
    assert tr.converged and np.max(np.abs(tr.data - ref.data) / scale) < 1e-12


def test_plain_kernel_is_the_paper_one_when_no_hook_is_given():
    """No hook: the hold is not integrated and nothing is added (bit-identical outputs)."""
    a = simulate_batch([COND])[0]
    b = simulate_batch([COND], state_hook=None, hook_q=None)[0]
    assert np.array_equal(a.data, b.data)
    hold = a.t < 0.0
    assert np.all(a['mandible_position_m'][hold] == 0.0)


def test_several_hooks_combine_forces_add_gains_multiply():
    fr = _example('hinge_viscous_friction')
    rf = _example('opener_stretch_reflex')
    vals = {'hinge_damping_n_s_m': 20.0, 'opener_stretch_gain_per_mm': 0.5}
    hook, q = batch_state_hook([fr, rf], vals, [COND])
    assert q.shape == (1, 2)
    both = simulate_batch([COND], n_sub=2, state_hook=hook, hook_q=q)[0]
    r0 = both.recruitment[1]
    stretch = np.maximum((both['opener_fibre_length_m'] - both['opener_fibre_length_m'][0])
                         * 1e3, 0.0)
    rel = both.t > 0.0
    assert np.allclose(both['opener_recruitment'][rel], (r0 * (1 + 0.5 * stretch))[rel],
                       rtol=1e-12)
    only = _run(rf, vals)[0]
    assert both.impact_velocity_m_s < only.impact_velocity_m_s - 1e-3   # the hinge brakes
    assert dataclasses.is_dataclass(both)


def test_a_hook_that_turns_nan_at_another_value_stops_synth_without_a_set(tmp_path):
    """Finite at the probe's mid-range, NaN at the synthesized magnitude."""
    f = _plugin(tmp_path, hook='out[0] = q[0] if q[0] < 1.8 else math.nan')
    out = tmp_path / 'set'
    cli.assert_refused_in_one_line(cli.synth_small('p_hook', f, out),
                                   'mechanism p_hook: state_hook made the simulation NaN or '
                                   'infinite')
    cli.assert_no_set_written(out)
