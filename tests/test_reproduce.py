"""The `reproduce` executable and its claims: ids, groups, verdicts and the held-out headline."""

import json
import subprocess
import sys

import numpy as np
import pytest

from jaw_sim_pkg.model.parameters import INDEX, set_values
from jaw_sim_pkg.reproduce import claims as claims_mod
from jaw_sim_pkg.reproduce.claims import Claim, stated

IDS = (['R1a', 'R1b', 'R2'] + [f'R3{c}' for c in 'abcdef'] + ['R4b', 'R4c', 'R5']
       + [f'R6{c}' for c in 'abcd'] + ['R7a', 'R7b', 'R9a', 'R9b']
       + [f'R10{c}' for c in 'abcd']
       + [f'R11{c}' for c in 'abc'] + [f'R12{c}' for c in 'abcde'] + [f'R13{c}' for c in 'abc']
       + [f'R14{c}' for c in 'abcde'] + ['R15a', 'R15b', 'R15c']
       + ['R17', 'R18', 'R19', 'R20', 'R21a', 'R21b', 'R22a', 'R22b', 'R23a', 'R23b', 'R24a',
          'R24b'])
NEW_IN_V2 = ('R17', 'R18', 'R19', 'R20', 'R21', 'R22', 'R23', 'R24')


@pytest.fixture(scope='module')
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp('reproduce')
    res = subprocess.run([sys.executable, '-m', 'jaw_sim_pkg.reproduce', '--parameters', 'paper',
                          '--out-dir', str(out), '--json', str(out / 'table.json')],
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    return out, json.loads((out / 'table.json').read_text()), res.stdout


def test_every_claim_id_is_in_the_table_once_with_its_group(report):
    _, rows, _ = report
    assert [r['id'] for r in rows] == IDS
    for r in rows:
        assert set(r) >= {'id', 'group', 'claim', 'paper', 'model', 'unit', 'tolerance', 'pass'}
        base = r['id'].rstrip('abcdef')
        assert r['group'] == ('fit' if base in claims_mod.FIT_IDS else 'held_out'), r['id']
    # the inputs of the model are not claims any more, and the new statements are held out
    assert not any(r['id'] in ('R4a', 'R8') or r['id'].startswith('R16') for r in rows)
    assert sum(r['id'].rstrip('ab') in NEW_IN_V2 for r in rows) >= 10


def test_held_out_pass_rate_is_printed_last_and_matches_the_json(report):
    _, rows, stdout = report
    held = [r for r in rows if r['group'] == 'held_out']
    met = sum(r['pass'] for r in held)
    last = stdout.strip().splitlines()[-1]
    assert last == (f'paper: held-out claims met {met} of {len(held)} '
                    f'({100.0 * met / len(held):.0f} %)')


def test_markdown_has_both_sets_and_embeds_the_figures(report):
    out, rows, _ = report
    md = (out / 'reproduction.md').read_text()
    assert 'model (paper)' in md and '5-95 % band' in md
    assert 'model (reconstructed)' in md and 'pass (reconstructed)' in md
    for name in ('fig4b', 'fig7', 'fig8', 'fig9'):
        assert f'![{name}]({name}.png)' in md
        png = out / f'{name}.png'
        assert png.stat().st_size > 10_000
        assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert 'Fopeners before unloading (was R4a)' in md


def test_verdicts_follow_the_stated_rules_on_constructed_claims():
    # tolerance: 10 %, but at least half a unit of the last stated digit
    assert stated(82.0, 0) == pytest.approx(8.2)
    assert stated(4.0, 0) == 0.5 and stated(0.03, 2) == 0.005
    assert Claim('R2', '', 9.0, 9.85, 'N', 0.9).passed
    assert not Claim('R2', '', 9.0, 9.95, 'N', 0.9).passed
    assert not Claim('R2', '', 9.0, float('nan'), 'N', 0.9).passed
    # inequalities and intervals
    assert Claim('R19', '', 52.0, 51.0, '%', 0.0, relation='<=').passed
    assert not Claim('R19', '', 52.0, 55.1, '%', 0.0, relation='<=').passed
    assert not Claim('R20', '', 0.01, 0.0, 'mm', 0.0, relation='>=').passed
    assert Claim('R4b', '', 10.5, 9.2, 'N', 0.5, relation='in', interval=(9.0, 12.0)).passed
    assert not Claim('R4b', '', 10.5, 8.4, 'N', 0.5, relation='in', interval=(9.0, 12.0)).passed
    # a range: each end against its own tolerance (0.1 N stated: +-0.05 N)
    rng = Claim('R7b', '', 1.0, 1.0, 'N', 0.19, ends=((0.1, 0.14, 0.05), (1.9, 1.8, 0.19)))
    assert rng.passed
    assert not Claim('R7b', '', 1.0, 1.0, 'N', 0.19,
                     ends=((0.1, 0.16, 0.05), (1.9, 1.8, 0.19))).passed
    assert Claim('R1a', '', 1, 1, '', 1).group == 'fit'
    assert Claim('R10a', '', 1, 1, '', 1).group == 'held_out'
    # R9 is the experiments' number (abstract), not the paper's model's: held out, not fitted
    assert Claim('R9a', '', 1, 1, '', 1).group == 'held_out'
    from jaw_sim_pkg.fitting import reconstruct
    assert 'R9' not in reconstruct.OBJECTIVE_IDS['paper']
    assert set(reconstruct.OBJECTIVE_IDS['paper']) == set(claims_mod.FIT_IDS)


def test_a_claim_passes_within_its_tolerance_and_fails_beyond():
    # exactly at the tolerance is met (the numbers are exact in binary), just beyond is not:
    # a value claim on either side, an inequality, an interval and a range's ends
    assert Claim('R2', '', 9.0, 9.5, 'N', 0.5).passed
    assert Claim('R2', '', 9.0, 8.5, 'N', 0.5).passed
    assert not Claim('R2', '', 9.0, 9.5 + 1e-9, 'N', 0.5).passed
    assert not Claim('R2', '', 9.0, 8.5 - 1e-9, 'N', 0.5).passed
    assert Claim('R17', '', 13.0, 13.5, 'ms', 0.5, relation='<=').passed
    assert not Claim('R17', '', 13.0, 13.5 + 1e-9, 'ms', 0.5, relation='<=').passed
    assert Claim('R20', '', 0.5, 0.25, 'mm', 0.25, relation='>=').passed
    assert not Claim('R20', '', 0.5, 0.25 - 1e-9, 'mm', 0.25, relation='>=').passed
    assert Claim('R4b', '', 10.5, 8.5, 'N', 0.5, relation='in', interval=(9.0, 12.0)).passed
    assert Claim('R4b', '', 10.5, 12.5, 'N', 0.5, relation='in', interval=(9.0, 12.0)).passed
    assert not Claim('R4b', '', 10.5, 12.5 + 1e-9, 'N', 0.5, relation='in',
                     interval=(9.0, 12.0)).passed
    ends = ((1.0, 1.5, 0.5), (4.0, 3.5, 0.5))
    assert Claim('R7a', '', 2.5, 2.5, 'N', 0.5, ends=ends).passed
    assert not Claim('R7a', '', 2.5, 2.5, 'N', 0.5,
                     ends=((1.0, 1.5 + 1e-9, 0.5), (4.0, 3.5, 0.5))).passed


def test_r20_r21_read_the_movement_until_the_rest_has_stopped_the_bar():
    # the paper's trial has Fend (Fig. 4B) and a decelerating jaw at its end ("2 N is produced
    # by deceleration"): the device trials run past the first contact and the movement ends
    # when the bar's velocity first falls to zero there
    p = set_values('paper')
    trials = claims_mod.simulate_claims(p)
    ref = trials[0]
    assert ref.condition == claims_mod.REF
    assert ref.t[-1] >= ref.impact_time_s + claims_mod.DEVICE_AFTER_IMPACT_S - 1e-4
    t_end = claims_mod.movement_end_s(ref)
    assert t_end > ref.impact_time_s
    i = int(np.searchsorted(ref.t, t_end))
    assert ref['lower_bar_velocity_m_s'][i] <= 0.0
    after = (ref.t > ref.impact_time_s) & (ref.t < t_end)
    assert np.all(ref['lower_bar_velocity_m_s'][after] > 0.0)     # the first stop on the rest
    assert np.max(ref['f_end_n'][ref.t <= t_end]) > 0.0       # the rest did the stopping
    # the closers' sheet turns back while their fibres still shorten
    m = (ref.t >= 0) & (ref.t <= t_end)
    lt = ref['closer_tendon_length_m'][m]
    turn = int(np.argmin(lt))
    assert turn < lt.size - 1 and ref['closer_fibre_velocity_m_s'][m][turn] < 0.0
    by = {c.id: c for c in claims_mod.compute(p, trials)}
    assert by['R20'].model == pytest.approx((lt[-1] - lt[turn]) / claims_mod.MM, rel=1e-9)
    # a trial cut at the first contact (v2.1) shows no re-lengthening at all
    cut = claims_mod.simulate_batch([claims_mod.REF], p, t_max_s=0.08, after_impact_s=0.0)
    r20_cut = {c.id: c for c in claims_mod.compute(p, cut + trials[1:])}['R20']
    assert r20_cut.model < 0.001 and not r20_cut.passed


def test_r10_is_read_on_the_bars_of_fig_9a(report):
    # the paper states "does not increase at distances of travel >4-6 mm" from a histogram at
    # 2, 4, 6, 8 mm: the model value is the first of those bars to reach 95 % of the tallest
    _, rows, _ = report
    for r in rows:
        if r['id'] in ('R10a', 'R10b', 'R10c'):
            assert r['model'] in (None, 2.0, 4.0, 6.0, 8.0), r     # None: never got to 8 mm
            assert r['pass'] == (r['model'] in (4.0, 6.0)), r


class _Trace:
    """A stand-in trial: one channel on a time grid."""

    def __init__(self, t, y):
        self.t, self._y = t, y

    def __getitem__(self, channel):
        return self._y


def test_fig7_claims_are_read_at_13_ms_over_one_ringing_period():
    p = set_values('paper')
    period = claims_mod.suspension_period_s(p)
    # the mandible/bar mode: 2 pi / sqrt(k (1/massm + 1/masslb)), some 300 Hz
    names = ('tooth_suspension_stiffness', 'mandible_mass', 'lower_bar_mass')
    k, m, mb = (p[INDEX[n]] for n in names)
    assert 1.0 / period == pytest.approx(np.sqrt(k * (1 / m + 1 / mb)) / (2 * np.pi))
    assert 200.0 < 1.0 / period < 500.0
    # a ringing at that period averages out: 9 N + 8 N sin(...) reads as 9 N at any phase
    # (within the linear interpolation on the 0.1 ms grid)
    t = np.arange(0.0, 0.03, 1e-4)
    for phase in (0.0, 1.0, 2.5):
        ring = _Trace(t, 9.0 + 8.0 * np.sin(2 * np.pi * t / period + phase))
        assert claims_mod.period_mean(ring, 'f', 0.013, period) == pytest.approx(9.0, abs=1e-3)
    trials = claims_mod.simulate_claims(p)
    by = {c.id: c for c in claims_mod.compute(p, trials)}
    ref = trials[0]
    assert ref.condition == claims_mod.REF
    assert by['R2'].model == pytest.approx(claims_mod.period_mean(ref, 'f_output_n', 0.013,
                                                                  period))
    assert by['R17'].model == pytest.approx(ref.impact_time_s * 1e3)
    # R6 tests the change of fibre length, so an unmoved fibre (change 0) cannot pass it
    assert by['R6b'].paper == pytest.approx(-0.02)
    assert not Claim('R6b', '', -0.02, 0.0, '1', 0.01).passed


def test_a_weaker_force_velocity_moves_the_held_out_ablation_claim():
    # R12 compares the jaw without force-velocity with the model: doubling Vmax weakens the
    # model's force-velocity limit, so the ablation's increase must shrink
    p = set_values('paper')
    base = {c.id: c.model for c in claims_mod.compute(p)}
    q = p.copy()
    q[INDEX['vmax_slow']] *= 2.0
    q[INDEX['vmax_fast']] *= 2.0
    faster = {c.id: c.model for c in claims_mod.compute(q)}
    assert faster['R12b'] < base['R12b'] - 5.0
    assert np.isfinite(base['R24a']) and faster['R24a'] > base['R24a']


def test_unwritable_output_folder_gives_one_line_error(tmp_path):
    blocker = tmp_path / 'file'
    blocker.write_text('x')
    res = subprocess.run([sys.executable, '-m', 'jaw_sim_pkg.reproduce', '--out-dir',
                          str(blocker / 'sub'), '--no-figures', '--no-sensitivity'],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 2
    assert 'cannot create output folder' in res.stderr and 'Traceback' not in res.stderr


def test_help_describes_every_option():
    res = subprocess.run([sys.executable, '-m', 'jaw_sim_pkg.reproduce', '--help'],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0
    text = ' '.join(res.stdout.split())
    assert 'held-out pass rate' in text
    for opt in ('--parameters', '--out-dir', '--json', '--no-figures', '--no-sensitivity',
                '--no-bands'):
        after = text.split(opt, 2)[-1].strip()
        assert after and not after.startswith('-'), f'{opt} has no help text'
