"""
The diagnosis report: JSON for scripts, markdown for people, PNG figures.

JSON keys: verdict, mechanism, explanation, located {signal, t_start_ms, t_end_ms,
conditions, signature, local}, fit {rms_before, rms_after, noise_floor, window_rms_before,
window_rms_after, window_noise_floor, signal}, parameters {name: {value, sd}}, candidates;
mechanisms (in order of acceptance: {name, kind, located, values {name: {value, sd}},
delta_bic, cv_gain}; ``mechanism`` is its first entry), look_alikes, remaining (the misfit
the final model leaves), discrepancy {signal: RMS in noise units}, calibration {name: {value,
sd, source}}, partial (mechanisms accepted but not named: the model with them still left a
located misfit), calibration_trials (the calibration stage, ``instrument``: conditions, trials,
device_chi2_per_residual, misfit, sensor_effects [{mechanism, delta_bic, accepted, values,
window_rms_after, window_noise_floor, leaves, at_bound}], chosen; None without calibration
trials), rounds, failed_evaluations, uncertainty_method.  Values in SI units.  A misfit
located in the calibration trials (``detected_by`` 'calibration trials') has its ``fit``
numbers from them: the device alone before, with the chosen sensor effect after.
"""

from __future__ import annotations

import json
import pathlib

import numpy as np

from ..mechanisms import LIBRARY
from ..model.parameters import REGISTRY
from . import figures as fig_mod
from . import locate as loc_mod
from . import uncertainty
from .dataset import SIGNAL_WORDS
from .explain import (CALIBRATION_TRIALS, MIN_DELTA_BIC, MIN_MARGIN_BIC, WINDOW_FACTOR,
                      Diagnosis, Verdict, calibration_view, discrepancy, located_in_calibration)
from .locate import MIN_WINDOW_S, Z_THRESHOLD
from .predict import mechanism_values


def as_dict(d: Diagnosis) -> dict:
    """Return the report of a diagnosis as JSON-ready data (SI units; keys in the docstring)."""
    loc = d.location
    fit = _fit_summary(d)
    explanation, pars = _explanation(d, fit)
    base_pars = {f.name: {'value': d.baseline.value_of(f.name),
                          'sd': _finite(d.baseline.uncertainty.get(f.name, np.nan))}
                 for f in d.baseline.free}
    return {
        'verdict': d.verdict.value,
        'mechanism': d.chosen.mechanism.name if d.chosen else None,
        'explanation': explanation,
        'located': loc.as_dict() if loc else None,
        'detected_by': d.detected_by or None,
        'fit': fit,
        'parameters': pars,
        'baseline_parameters': base_pars,
        'candidates': [_candidate(c) for c in d.candidates],
        'conditions': [cd.condition.label for cd in d.data],
        'trials': int(sum(cd.n for cd in d.data)),
        'mechanisms': [_effect(c, d.final) for c in d.accepted],
        'look_alikes': list(d.look_alikes),
        'partial': list(d.partial),
        'removed_by_elimination': list(d.removed),
        'remaining': d.remaining.as_dict() if d.remaining is not None else None,
        'discrepancy': _discrepancy(d),
        'calibration': _calibration(d),
        'calibration_trials': _calibration_stage(d),
        'rounds': [[round_entry(c) for c in r] for r in d.rounds],
        # why each fit's optimizer stopped (``diagnosis.optimize.Status``): a budget spent
        # (MAX_STEPS) is not convergence, and its chi-square is an upper bound of the optimum's
        'optimizer': {'baseline': d.baseline.status,
                      'final': d.final.status if d.final is not None else None},
        'failed_evaluations': int(d.baseline.n_failed + sum(
            c.fit.n_failed for r in d.rounds for c in r if c.fit is not None)),
        'uncertainty_method': uncertainty.method(),
    }


def _fit_summary(d: Diagnosis) -> dict:
    """RMS residuals (noise units) before and after, overall and in the located window."""
    if located_in_calibration(d):
        return {**_fit_summary(calibration_view(d)), 'trials': 'calibration'}
    loc = d.location
    signal = loc.signal if loc else 'force_n'
    after_fit = d.final if (d.chosen and d.final is not None) else d.baseline
    rb, floor = loc_mod.overall_rms(d.data, d.baseline.prediction, signal)
    ra, _ = loc_mod.overall_rms(d.data, after_fit.prediction, signal)
    fit = {'signal': SIGNAL_WORDS[signal], 'rms_before': rb, 'rms_after': ra, 'noise_floor': floor}
    if loc:
        wb, wf = loc_mod.window_rms(d.data, d.baseline.prediction, loc)
        wa, _ = loc_mod.window_rms(d.data, after_fit.prediction, loc)
        fit.update(window_rms_before=wb, window_rms_after=wa, window_noise_floor=wf)
    return fit


def _explanation(d: Diagnosis, fit: dict) -> tuple[str, dict]:
    """Return the verdict's explanation and the named mechanism's fitted parameters."""
    loc = d.location
    if d.verdict == Verdict.MISSING_PHYSICS:
        m = d.chosen.mechanism
        names = ' + '.join(c.mechanism.name for c in d.accepted) or m.name
        explanation = (f'{m.summary} Refitting with {names} removes the misfit ('
                       f'{loc.signature}): the residual in the window falls from '
                       f'{fit["window_rms_before"]:.3g} to {fit["window_rms_after"]:.3g} '
                       f'against a noise floor of {fit["window_noise_floor"]:.3g}.')
        pars = {k: {'value': v, 'sd': d.chosen.fit.uncertainty.get(k, float('nan'))}
                for k, v in mechanism_values(d.chosen.fit.values).items()}
        return explanation, pars
    if d.verdict == Verdict.UNEXPLAINED and located_in_calibration(d):
        tried = d.calibration_stage.trials
        ok = [t for t in tried if t.accepted]
        if len(ok) > 1:
            why = ('sensor effects explain it about equally well ('
                   + ', '.join(f'{t.mechanism.name} (delta BIC {t.delta_bic:.0f})' for t in ok)
                   + '), so none is named')
        elif tried:
            why = ('no sensor effect among the candidates removes it ('
                   + ', '.join(t.mechanism.name for t in tried) + ' tried)')
        else:
            why = 'no candidate is a sensor effect that acts on calibration trials'
        return f'A misfit beyond noise remains ({loc.signature}) and {why}. {d.description}.', {}
    if d.verdict == Verdict.UNEXPLAINED and d.partial:
        names = ', '.join(d.partial)
        return (f'A misfit beyond noise remains ({loc.signature}).  Accepted on their own '
                f'windows ({names}), the mechanisms removed part of the mismatch, but the '
                f'model with them still leaves a misfit that stands out of the noise: what '
                f'they explain is partial, and a look-alike of what is missing cannot be '
                f'ruled out, so nothing is named.  Data-driven description: '
                f'{d.description}'), {}
    if d.verdict == Verdict.UNEXPLAINED:
        accepted = [c for c in d.candidates if c.accepted]
        if accepted:
            rivals = ', '.join(f'{c.mechanism.name} (delta BIC {c.delta_bic:.0f})'
                               for c in d.candidates[:2])
            why = (f'candidates explain it about equally well ({rivals}), so none is '
                   f'named')
        else:
            why = 'no candidate mechanism removes it'
        sensing = (f'  The sensor effect the calibration trials called for '
                   f'({", ".join(c.mechanism.name for c in d.accepted)}) is in every model.'
                   if d.accepted else '')
        return (f'A misfit beyond noise remains ({loc.signature}) and {why}. '
                f'Data-driven description: {d.description}{sensing}'), {}
    return ('The baseline model, refitted, matches the recordings within the noise '
            'estimated from the trial-to-trial spread; no misfit is located.'), {}


def _candidate(c) -> dict:
    """One first-round candidate of the report's ``candidates`` list."""
    return {'mechanism': c.mechanism.name, 'kind': c.mechanism.kind,
            'accepted': bool(c.accepted), 'delta_bic': c.delta_bic,
            'window_rms_after': _finite(c.window_rms),
            'window_noise_floor': _finite(c.window_floor),
            'cv_gain': _finite(c.cv_gain), 'refitted': c.refitted,
            'values': mechanism_values(c.fit.values if c.fit is not None else {})}


def round_entry(c) -> dict:
    """One candidate of one selection round (the report's ``rounds``)."""
    return {'mechanism': c.mechanism.name, 'kind': c.mechanism.kind,
            'delta_bic': _finite(c.delta_bic), 'screened_delta_bic':
            _finite(c.screened_delta_bic), 'cv_gain': _finite(c.cv_gain),
            'refitted': c.refitted, 'accepted': bool(c.accepted),
            'provisional': bool(c.provisional), 'screen_start': c.screen_start,
            'optimizer': c.fit.status if c.fit is not None else None,
            'at_bound': list(c.at_bound)}


def _effect(c, final=None) -> dict:
    """
    Return one accepted mechanism of the report's ``mechanisms`` list (SI units).

    Its values are the final model's (every accepted mechanism in it), where it is there.
    """
    names = {q.name for q in c.mechanism.parameters}
    f = final if final is not None and c.mechanism in final.mechanisms else c.fit
    return {'name': c.mechanism.name, 'kind': c.mechanism.kind,
            'located': c.location.as_dict() if c.location is not None else None,
            'values': {k: {'value': float(v), 'sd': _finite(f.uncertainty.get(k, np.nan))}
                       for k, v in f.values.items() if k in names},
            'delta_bic': float(c.delta_bic), 'cv_gain': _finite(c.cv_gain),
            'window_rms_after': _finite(c.window_rms), 'window_noise_floor':
            _finite(c.window_floor)}


def _calibration_stage(d) -> dict | None:
    """Return the calibration stage (``instrument.CalibrationStage``): misfit, explanation."""
    st = d.calibration_stage
    if st is None:
        return None
    return {'conditions': [cd.condition.label for cd in st.data],
            'trials': int(sum(cd.n for cd in st.data)),
            'device_chi2_per_residual': st.device.chi2 / st.device.n_residuals,
            'misfit': st.misfit.as_dict() if st.misfit is not None else None,
            'sensor_effects': [{'mechanism': t.mechanism.name, 'delta_bic': float(t.delta_bic),
                                'accepted': bool(t.accepted),
                                'values': mechanism_values(t.fit.values),
                                'window_rms_after': _finite(t.window_rms),
                                'window_noise_floor': _finite(t.window_floor),
                                'leaves': t.leaves.as_dict() if t.leaves else None,
                                'at_bound': list(t.at_bound)} for t in st.trials],
            'chosen': st.mechanism.name if st.mechanism is not None else None}


def _discrepancy(d) -> dict:
    """RMS of the final model's residual per signal, in noise units (1 = at the noise)."""
    final = d.final if d.final is not None else d.baseline
    return {SIGNAL_WORDS[k]: v for k, v in discrepancy(d.data, final).items()}


def _calibration(d) -> dict:
    """Device and sensor constants: declared, from calibration trials, or fitted as nuisance."""
    final = d.final if d.final is not None else d.baseline
    declared = d.data[0].calibration if d.data else {}
    trials = d.data[0].calibration_prior if d.data else {}
    out = {k: {'value': float(v), 'sd': 0.0, 'source': 'recordings (declared)'}
           for k, v in declared.items()}
    for f in final.free:
        if f.role != 'calibration':
            continue
        source = ('calibration trials, refined by the subject\'s fit' if f.name in trials
                  else 'fitted (nuisance parameter with a prior)')
        out[f.name] = {'value': final.value_of(f.name),
                       'sd': _finite(final.uncertainty.get(f.name, np.nan)), 'source': source}
        if f.name in trials:
            out[f.name]['calibration_trials'] = {'value': float(trials[f.name][0]),
                                                 'sd': _finite(trials[f.name][1])}
    return out


def _finite(x):
    """JSON has no NaN: None where a number is not defined."""
    return float(x) if np.isfinite(x) else None


# signal word of the JSON -> (unit shown, factor from SI); the JSON stays SI
_UNITS = {'force': ('N', 1.0), 'position': ('mm', 1e3), 'velocity': ('m/s', 1.0)}
_KNOWN_KEYS = {'verdict', 'mechanism', 'explanation', 'located', 'detected_by', 'fit',
               'parameters', 'baseline_parameters', 'candidates', 'conditions', 'trials'}


def markdown(rep: dict, figures: list | None = None, notes: dict | None = None) -> str:
    """
    Render a report dict (``as_dict``) as markdown, for a reader who has not seen the code.

    Every number carries its unit or says that it is in noise floors; ``figures`` (file
    names next to report.md) are linked with what they show.  Keys this renderer does not
    know (added by a later finder) are rendered generically at the end, never dropped.
    """
    lines = [f'# Diagnosis: {rep["verdict"]}', '', rep['explanation'], '',
             '## What this verdict means', '', _meaning(rep), '']
    if rep.get('located'):
        lines += _located(rep)
    lines += _fit_table(rep)
    lines += _mechanisms(rep)
    if rep.get('parameters'):
        lines += ['', '## Fitted mechanism parameters', ''] + _parameter_table(rep['parameters'])
    if rep.get('baseline_parameters'):
        lines += ['', '## Refitted parameters of the paper\'s model (baseline refit)', '']
        lines += _parameter_table(rep['baseline_parameters'])
    if rep.get('candidates'):
        lines += _candidates(rep)
    lines += _extra(rep)
    if figures:
        lines += _figure_links(rep, figures, notes or {})
    return '\n'.join(lines) + '\n'


def _meaning(rep: dict) -> str:
    """One paragraph: what the verdict says about the model, and how sure it is."""
    n = rep.get('trials')
    k = len(rep.get('conditions') or ())
    data = f'{n} trials in {k} conditions' if n else 'the recordings'
    names = _mechanism_names(rep)
    if rep['verdict'] == Verdict.MISSING_PHYSICS:
        c = next((c for c in rep.get('candidates', ()) if c['mechanism'] == names[0]), None)
        rivals = [x['delta_bic'] for x in rep.get('candidates', ())
                  if x['mechanism'] not in names]
        margin = (f' and beats the next candidate by {c["delta_bic"] - max(rivals):.0f} '
                  f'(at least {MIN_MARGIN_BIC:g} is required)' if c and rivals else '')
        gain = f' lowers the BIC by {c["delta_bic"]:.0f}{margin} and' if c else ''
        named = ' and '.join(f'**{m}**' for m in names)
        return (f'The paper\'s model, refitted to {data}, misses a systematic difference '
                f'larger than their noise, and adding {named} to the model removes it: the '
                f'refit with it{gain} brings the residual in the located window to '
                f'within {WINDOW_FACTOR:g} times the noise floor.  Only the library\'s '
                f'candidates were tried, under the same optimizer, budget and start; a '
                f'mechanism outside the library with the same signature would be named the '
                f'same way, so read the name as "the known physics that fits", not as proof '
                f'of the cause.  A BIC difference of {MIN_DELTA_BIC:g} or more is "very '
                f'strong" evidence (Kass and Raftery 1995); how often the finder names the '
                f'right mechanism at a given magnitude is measured by bench/finder_power.py '
                f'(README, "Blind benchmark").' + _instrument_note(rep))
    if rep['verdict'] == Verdict.UNEXPLAINED and rep.get('detected_by') == CALIBRATION_TRIALS:
        return ('The device and its sensors, fitted to the calibration trials (the bar '
                'released against known fixtures, no subject), leave a systematic difference '
                'larger than their noise (located below).  No muscle acts in those trials: '
                'the instrument does something the device model lacks, and no sensor effect '
                'among the candidates removes it unambiguously.  The subject\'s recordings are '
                'read through that instrument, so nothing is named for them either: a fit of '
                'the subject would bend its parameters to the instrument\'s error.  Give the '
                'sensor effect you suspect as a plug-in with a ``sensor`` hook (README, '
                '"Writing a mechanism").')
    if rep['verdict'] == Verdict.UNEXPLAINED:
        return (f'The paper\'s model, refitted to {data}, misses a systematic difference '
                f'larger than their noise (located below), but no candidate mechanism of the '
                f'library removes it unambiguously: either none brings the residual in the '
                f'window to within {WINDOW_FACTOR:g} times the noise floor with a BIC gain of '
                f'at least {MIN_DELTA_BIC:g}, or two do within {MIN_MARGIN_BIC:g} of each '
                f'other.  The finder then names nothing rather than guess; the sparse '
                f'regression above says which model states the residual follows, a starting '
                f'point for a new mechanism.')
    return (f'The paper\'s model, refitted to {data}, matches them within their noise: no '
            f'residual stays beyond {Z_THRESHOLD:g} noise floors for {MIN_WINDOW_S * 1e3:g} ms '
            f'or longer in a quarter of the conditions, and no candidate mechanism improves '
            f'the BIC by {MIN_DELTA_BIC:g} or more.  This bounds what can hide: a missing '
            f'effect smaller than that (bench/finder_power.py measures the smallest magnitude '
            f'found per mechanism) is not excluded.')


def _instrument_note(rep: dict) -> str:
    """Return a sentence on a sensor effect the calibration trials called for ('' if none)."""
    st = rep.get('calibration_trials') or {}
    chosen = next((t for t in st.get('sensor_effects', ()) if t['mechanism'] == st.get(
        'chosen')), None)
    if chosen is None:
        return ''
    return (f'  **{chosen["mechanism"]}** was found on the calibration trials alone (no '
            f'subject): the device fitted without it leaves a misfit there, and with it the '
            f'BIC falls by {chosen["delta_bic"]:.0f} and nothing is left beyond the noise.  It '
            f'is part of every model of the subject, the baseline\'s included, held to the '
            f'values those trials gave.')


def _mechanism_names(rep: dict) -> list:
    """Return the named mechanism(s): a ``mechanisms`` list if there is one, else ``mechanism``."""
    many = rep.get('mechanisms')
    if isinstance(many, list) and many:
        return [m if isinstance(m, str) else m.get('mechanism', m.get('name', '?'))
                for m in many]
    return [rep['mechanism']] if rep.get('mechanism') else []


def _located(rep: dict) -> list:
    loc = rep['located']
    found = {'locator': 'stands out of the noise in the residual map',
             'likelihood': 'spread too thinly to stand out in the residual map; found by '
                           'the BIC gain of a refit with a mechanism (window: where that '
                           'refit improved the fit)',
             CALIBRATION_TRIALS: 'in the calibration trials (the bar released against known '
                                 'fixtures, no subject): the device and its sensors, fitted '
                                 'to them alone, leave it'}.get(rep.get('detected_by'), '')
    return ['## Located misfit', '', f'- signal: {loc["signal"]}',
            f'- detected: {found}',
            f'- window: {loc["t_start_ms"]} to {loc["t_end_ms"]} ms after the release',
            f'- worst conditions (F: initial force [N], MO: mouth opening [mm], TD: travel '
            f'[mm]): {", ".join(loc["conditions"])}',
            f'- signature: {loc["signature"]}', '']


def _fit_table(rep: dict) -> list:
    f = rep['fit']
    unit, k = _UNITS.get(f['signal'], ('SI', 1.0))
    named = _mechanism_names(rep)
    after = ('+ ' + ' + '.join(named)) if named else 'no mechanism named: the baseline'
    lines = ['## Fit', '',
             f'Residual = recording mean minus model, RMS over conditions and time, of the '
             f'{f["signal"]} in {unit}.  The noise floor is the standard error of the '
             f'condition means (from the trial-to-trial spread): a model that explains '
             f'everything but noise has a residual near 1 noise floor.', '',
             f'| {f["signal"]} residual, RMS | before: baseline refit [{unit}] | after: '
             f'{after} [{unit}] | noise floor [{unit}] | before / floor | after / floor |',
             '|---|---|---|---|---|---|']
    rows = [('overall', 'rms_before', 'rms_after', 'noise_floor')]
    if 'window_rms_before' in f:
        loc = rep.get('located') or {}
        rows.append((f'located window ({loc.get("t_start_ms")}-{loc.get("t_end_ms")} ms)',
                     'window_rms_before', 'window_rms_after', 'window_noise_floor'))
    for label, b, a, fl in rows:
        lines.append(f'| {label} | {_num(f[b] * k)} | {_num(f[a] * k)} | {_num(f[fl] * k)} '
                     f'| {_ratio(f[b], f[fl])} | {_ratio(f[a], f[fl])} |')
    return lines


def _mechanisms(rep: dict) -> list:
    """Several named mechanisms (a ``mechanisms`` list of dicts): one row each."""
    many = rep.get('mechanisms')
    if not (isinstance(many, list) and many and isinstance(many[0], dict)):
        return []
    keys = [key for key in many[0] if key not in ('mechanism', 'name') and (
        _scalar(many[0][key]) or key in ('located', 'values'))]
    lines = ['', '## Named mechanisms', '', '| mechanism | ' + ' | '.join(keys) + ' |',
             '|---|' + '---|' * len(keys)]
    for m in many:
        lines.append(f'| {m.get("mechanism", m.get("name", "?"))} | '
                     + ' | '.join(_effect_cell(key, m.get(key)) for key in keys) + ' |')
    return lines


def _effect_cell(key, value) -> str:
    """Render a cell of the named-mechanisms table: windows and fitted sizes, with units."""
    if key == 'located' and isinstance(value, dict):
        conds = ', '.join(value.get('conditions', [])[:3])
        return (f'{value.get("signal", "")} {value.get("t_start_ms")} to {value.get("t_end_ms")} '
                f'ms ({conds})')
    if key == 'values' and isinstance(value, dict):
        return '; '.join(f'{n} = {v.get("value"):.4g} +- {_num(v.get("sd"))} [{_describe(n)[0]}])'
                         for n, v in value.items() if isinstance(v, dict))
    return _cell(value)


def _candidates(rep: dict) -> list:
    shared = rep.get('detected_by') == 'locator' and rep.get('located')
    unit, k = _UNITS.get(rep['located']['signal'], ('SI', 1.0)) if shared else ('', 1.0)
    head = (f'window residual after [{unit}] | noise floor [{unit}] | ' if shared else '')
    lines = ['', '## Candidates (same optimizer, budget and start)', '',
             'delta BIC = BIC of the baseline refit minus BIC of the candidate\'s refit: '
             'positive favours the candidate.  '
             + ('All candidates are judged on the located window.' if shared else
                'Each candidate is judged on the window where its own refit improved the '
                'fit, which may be on another signal, so only the ratio to the noise floor '
                'is comparable between rows.'),
             '',
             f'| mechanism | accepted | delta BIC | {head}window residual / floor |',
             '|---|---|---|' + ('---|---|' if shared else '') + '---|']
    for c in rep['candidates']:
        r = _ratio(c['window_rms_after'], c['window_noise_floor'])
        why = ''
        if not c['accepted']:
            reasons = []
            if c['delta_bic'] < MIN_DELTA_BIC:
                reasons.append(f'delta BIC < {MIN_DELTA_BIC:g}')
            ratio = _safe_ratio(c['window_rms_after'], c['window_noise_floor'])
            if ratio is None or ratio > WINDOW_FACTOR:
                reasons.append(f'window > {WINDOW_FACTOR:g} x floor')
            why = f' ({", ".join(reasons)})' if reasons else ''
        vals = (f'{_num(_scaled(c["window_rms_after"], k))} | '
                f'{_num(_scaled(c["window_noise_floor"], k))} | ' if shared else '')
        lines.append(f'| {c["mechanism"]} | {"yes" if c["accepted"] else "no" + why} | '
                     f'{c["delta_bic"]:.1f} | {vals}{r} |')
    if any(c['delta_bic'] < 0 for c in rep['candidates']):
        lines += ['', 'A negative delta BIC: the candidate\'s refit ended with a worse fit '
                  'than the baseline refit.  Each candidate contains the baseline (its '
                  'mechanism at zero is the paper\'s model), so at its true optimum it could '
                  'lose no more than the BIC penalty of its extra parameters (k ln n, with '
                  'ln n between 5 and 10 for sets of this size); a larger loss means the '
                  'refit did not reach that optimum within the fixed evaluation budget, '
                  'starting with the mechanism switched on.  '
                  'Read it as "not supported at the magnitudes the refit explored", not as '
                  'evidence that the mechanism is absent.']
    return lines


def _extra(rep: dict) -> list:
    """Keys a later finder added (e.g. discrepancy, calibration): rendered, never dropped."""
    lines = []
    for key in rep:
        if key in _KNOWN_KEYS or key == 'mechanisms':
            continue
        value = rep[key]
        lines += ['', f'## {key.replace("_", " ").capitalize()}', '']
        if isinstance(value, dict):
            lines += ['| | |', '|---|---|']
            lines += [f'| {k} | {_cell(v)} |' for k, v in value.items()]
        elif isinstance(value, list) and value and isinstance(value[0], dict):
            cols = list(value[0])
            lines += ['| ' + ' | '.join(cols) + ' |', '|' + '---|' * len(cols)]
            lines += ['| ' + ' | '.join(_cell(v.get(c)) for c in cols) + ' |' for v in value]
        else:
            lines.append(_cell(value))
    return lines


def _figure_links(rep: dict, figures: list, notes: dict) -> list:
    after = ('the refit with the named mechanism' if _mechanism_names(rep) else
             'the refit of the best candidate (not named)')
    rows = ('the whole trial, a zoom on the located window (shaded), and the residual in '
            'noise floors' if rep.get('located') else
            'the whole trial (twice: no window was located), and the residual in noise floors')
    text = {
        'overlay.png': f'the recordings (mean and standard error over trials) against the '
                       f'baseline refit and {after}, for the worst conditions: {rows} '
                       f'(grey band: +-1, dashed: +-3)',
        'residual_map.png': 'the smoothed residual in noise floors over time x condition, '
                            'before and after; the located window is outlined, black ticks '
                            'mark each condition\'s impact, grey is no data',
    }
    lines = ['', '## Figures', '']
    for name in figures:
        lines += [f'- [{name}]({name}): {text.get(name, "")}', '', f'![{name}]({name})', '']
        if notes.get(name):
            lines += [notes[name], '']
    return lines


def _parameter_table(pars: dict) -> list:
    """Rows name | value | SD | unit | what it is, from the registry (or the mechanism)."""
    lines = ['| parameter | refitted value | SD | model default | unit | what it is |',
             '|---|---|---|---|---|---|']
    for name, v in pars.items():
        unit, default, text = _describe(name)
        lines.append(f'| {name} | {_num(v.get("value"))} | {_num(v.get("sd"), ".2g")} | '
                     f'{_num(default)} | {unit} | {text} |')
    return lines


def _describe(name: str) -> tuple:
    """Return (unit, registry value, description) of a parameter ('1': no unit)."""
    if name in REGISTRY:
        p = REGISTRY[name]
        return p.unit or '1', p.value, p.description
    for m in LIBRARY.values():
        for p in m.parameters:
            if p.name == name:
                return p.unit or '1', None, p.description
    return '', None, ''


def _scalar(x) -> bool:
    return x is None or isinstance(x, (bool, int, float, str))


def _cell(x) -> str:
    if isinstance(x, float):
        return _num(x)
    if isinstance(x, (dict, list)):
        return json.dumps(x, default=str)[:200]
    return '-' if x is None else str(x)


def _scaled(x, k):
    return None if x is None else x * k


def _safe_ratio(a, b):
    if a is None or b is None or not b:
        return None
    return a / b


def _ratio(a, b) -> str:
    r = _safe_ratio(a, b)
    return '-' if r is None else f'{r:.2f}'


def _num(x, fmt: str = '.4g') -> str:
    return '-' if x is None or (isinstance(x, float) and not np.isfinite(x)) else \
        format(x, fmt)


def figures(d: Diagnosis, out_dir: pathlib.Path) -> list[pathlib.Path]:
    """Write overlay.png and residual_map.png (diagnosis/figures.py) and return their paths."""
    return fig_mod.write_all(d, pathlib.Path(out_dir))[0]


def write(d: Diagnosis, json_path=None, out_dir=None, with_figures=True) -> dict:
    rep = as_dict(d)
    if json_path:
        pathlib.Path(json_path).write_text(json.dumps(rep, indent=2, default=_jsonable))
    if out_dir:
        out_dir = pathlib.Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        pngs, notes = [], {}
        if with_figures:
            pngs, notes = fig_mod.write_all(d, out_dir)
        (out_dir / 'report.md').write_text(markdown(rep, [p.name for p in pngs], notes))
    return rep


def _jsonable(x):
    if isinstance(x, (np.floating, np.integer, np.bool_)):
        return x.item()
    raise TypeError(type(x))
