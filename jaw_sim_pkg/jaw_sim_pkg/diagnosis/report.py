"""
The diagnosis report: JSON for scripts, markdown for people, PNG figures.

JSON keys: verdict, mechanism, explanation, located {signal, t_start_ms, t_end_ms,
conditions, signature, local}, fit {rms_before, rms_after, noise_floor, window_rms_before,
window_rms_after, window_noise_floor, signal}, parameters {name: {value, sd}}, candidates;
mechanisms (in order of acceptance: {name, kind, located, values {name: {value, sd}},
delta_bic, cv_gain}; ``mechanism`` is its first entry), look_alikes, remaining (the misfit
the final model leaves), discrepancy {signal: RMS in noise units}, calibration {name: {value,
sd, source}}, rounds, failed_evaluations, uncertainty_method.  Values in SI units.
"""

from __future__ import annotations

import json
import pathlib

import numpy as np

from . import locate as loc_mod
from .dataset import SIGNAL_WORDS
from .explain import Diagnosis


def as_dict(d: Diagnosis) -> dict:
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
    if d.verdict == 'missing_physics':
        m = d.chosen.mechanism
        names = ' + '.join(c.mechanism.name for c in d.accepted) or m.name
        explanation = (f'{m.summary} Refitting with {names} removes the misfit ('
                       f'{loc.signature}): the residual in the window falls from '
                       f'{fit["window_rms_before"]:.3g} to {fit["window_rms_after"]:.3g} '
                       f'against a noise floor of {fit["window_noise_floor"]:.3g}.')
        pars = {k: {'value': v, 'sd': d.chosen.fit.uncertainty.get(k, float('nan'))}
                for k, v in d.chosen.fit.values.items()}
    elif d.verdict == 'unexplained':
        accepted = [c for c in d.candidates if c.accepted]
        if accepted:
            rivals = ', '.join(f'{c.mechanism.name} (delta BIC {c.delta_bic:.0f})'
                               for c in d.candidates[:2])
            why = (f'candidates explain it about equally well ({rivals}), so none is '
                   f'named')
        else:
            why = 'no candidate mechanism removes it'
        explanation = (f'A misfit beyond noise remains ({loc.signature}) and {why}. '
                       f'Data-driven description: {d.description}')
        pars = {}
    else:
        explanation = ('The baseline model, refitted, matches the recordings within the noise '
                       'estimated from the trial-to-trial spread; no misfit is located.')
        pars = {}
    base_pars = {f.name: {'value': d.baseline.value_of(f.name),
                          'sd': _finite(d.baseline.uncertainty.get(f.name, np.nan))}
                 for f in d.baseline.free}
    return {
        'verdict': d.verdict,
        'mechanism': d.chosen.mechanism.name if d.chosen else None,
        'explanation': explanation,
        'located': loc.as_dict() if loc else None,
        'detected_by': d.detected_by or None,
        'fit': fit,
        'parameters': pars,
        'baseline_parameters': base_pars,
        'candidates': [{'mechanism': c.mechanism.name, 'kind': c.mechanism.kind,
                        'accepted': bool(c.accepted), 'delta_bic': c.delta_bic,
                        'window_rms_after': _finite(c.window_rms),
                        'window_noise_floor': _finite(c.window_floor),
                        'cv_gain': _finite(c.cv_gain), 'refitted': c.refitted,
                        'values': c.fit.values if c.fit is not None else {}}
                       for c in d.candidates],
        'conditions': [cd.condition.label for cd in d.data],
        'trials': int(sum(cd.n for cd in d.data)),
        'mechanisms': [_effect(c) for c in d.accepted],
        'look_alikes': list(d.look_alikes),
        'removed_by_elimination': list(d.removed),
        'remaining': d.remaining.as_dict() if d.remaining is not None else None,
        'discrepancy': _discrepancy(d),
        'calibration': _calibration(d),
        'rounds': [[{'mechanism': c.mechanism.name, 'kind': c.mechanism.kind,
                     'delta_bic': _finite(c.delta_bic), 'screened_delta_bic':
                     _finite(c.screened_delta_bic), 'cv_gain': _finite(c.cv_gain),
                     'refitted': c.refitted, 'accepted': bool(c.accepted)} for c in r]
                   for r in d.rounds],
        'failed_evaluations': int(d.baseline.n_failed + sum(
            c.fit.n_failed for r in d.rounds for c in r if c.fit is not None)),
        'uncertainty_method': UNCERTAINTY_METHOD,
    }


UNCERTAINTY_METHOD = ('1-sigma from the Gauss-Newton curvature (Jacobian) at the MAP optimum, '
                      'scaled by the reduced chi-square when above 1; residuals in noise units of '
                      'the condition means (standard errors over trials)')


def _effect(c) -> dict:
    """One accepted mechanism of the report's ``mechanisms`` list (SI units)."""
    names = {q.name for q in c.mechanism.parameters}
    return {'name': c.mechanism.name, 'kind': c.mechanism.kind,
            'located': c.location.as_dict() if c.location is not None else None,
            'values': {k: {'value': float(v), 'sd': _finite(c.fit.uncertainty.get(k, np.nan))}
                       for k, v in c.fit.values.items() if k in names},
            'delta_bic': float(c.delta_bic), 'cv_gain': _finite(c.cv_gain),
            'window_rms_after': _finite(c.window_rms), 'window_noise_floor':
            _finite(c.window_floor)}


def _discrepancy(d) -> dict:
    """RMS of the final model's residual per signal, in noise units (1 = at the noise)."""
    from .explain import discrepancy
    final = d.final if d.final is not None else d.baseline
    return {SIGNAL_WORDS[k]: v for k, v in discrepancy(d.data, final).items()}


def _calibration(d) -> dict:
    """Device and sensor constants: declared by the recordings, or fitted as nuisance."""
    final = d.final if d.final is not None else d.baseline
    declared = d.data[0].calibration if d.data else {}
    out = {k: {'value': float(v), 'sd': 0.0, 'source': 'recordings (declared)'}
           for k, v in declared.items()}
    for f in final.free:
        if f.role == 'calibration':
            out[f.name] = {'value': final.value_of(f.name),
                           'sd': _finite(final.uncertainty.get(f.name, np.nan)),
                           'source': 'fitted (nuisance parameter with a prior)'}
    return out


def _finite(x):
    """JSON has no NaN: None where a number is not defined."""
    return float(x) if np.isfinite(x) else None


def markdown(rep: dict) -> str:
    lines = [f'# Diagnosis: {rep["verdict"]}', '', rep['explanation'], '']
    if rep['located']:
        loc = rep['located']
        found = {'locator': 'stands out of the noise in the residual map',
                 'likelihood': 'spread too thinly to stand out in the residual map; found by '
                               'the BIC gain of a refit with a mechanism (window: where that '
                               'refit improved the fit)'}.get(rep.get('detected_by'), '')
        lines += ['## Located misfit', '', f'- signal: {loc["signal"]}',
                  f'- detected: {found}',
                  f'- window: {loc["t_start_ms"]} to {loc["t_end_ms"]} ms from release',
                  f'- worst conditions: {", ".join(loc["conditions"])}',
                  f'- signature: {loc["signature"]}', '']
    f = rep['fit']
    lines += ['## Fit', '', '| | before | after | noise floor |', '|---|---|---|---|',
              f'| overall RMS ({f["signal"]}) | {f["rms_before"]:.4g} | {f["rms_after"]:.4g} '
              f'| {f["noise_floor"]:.4g} |']
    if 'window_rms_before' in f:
        lines.append(f'| located window RMS | {f["window_rms_before"]:.4g} | '
                     f'{f["window_rms_after"]:.4g} | {f["window_noise_floor"]:.4g} |')
    if rep['parameters']:
        lines += ['', '## Fitted mechanism parameters', '', '| parameter | value | SD |',
                  '|---|---|---|']
        lines += [f'| {k} | {v["value"]:.4g} | {v["sd"]:.2g} |'
                  for k, v in rep['parameters'].items()]
    if rep['candidates']:
        lines += ['', '## Candidates (same optimizer, budget and start)', '',
                  '| mechanism | accepted | delta BIC | window RMS after | floor |',
                  '|---|---|---|---|---|']
        lines += [f'| {c["mechanism"]} | {"yes" if c["accepted"] else "no"} | '
                  f'{c["delta_bic"]:.1f} | {_num(c["window_rms_after"])} | '
                  f'{_num(c["window_noise_floor"])} |' for c in rep['candidates']]
    return '\n'.join(lines) + '\n'


def effects_markdown(rep: dict) -> str:
    """Render the sections on the effects found, the calibration and the discrepancy."""
    lines = ['', '## Effects found (in order of acceptance)', '']
    if rep.get('mechanisms'):
        lines += ['| # | mechanism | kind | window [ms] | signal | conditions | values (SI, '
                  '+- 1 sd) | delta BIC | cv gain |', '|---|---|---|---|---|---|---|---|---|']
        for k, m in enumerate(rep['mechanisms'], 1):
            loc = m['located'] or {}
            vals = ', '.join(f'{n} = {v["value"]:.4g} +- {_num(v["sd"])}'
                             for n, v in m['values'].items())
            lines.append(f'| {k} | {m["name"]} | {m["kind"]} | {loc.get("t_start_ms", "-")} to '
                         f'{loc.get("t_end_ms", "-")} | {loc.get("signal", "-")} | '
                         f'{", ".join(loc.get("conditions", [])[:4])} | {vals} | '
                         f'{m["delta_bic"]:.1f} | {_num(m["cv_gain"])} |')
    else:
        lines.append('None accepted.')
    if rep.get('look_alikes'):
        lines += ['', 'Look-alikes (within 10 BIC of each other, so none of them is named): '
                  + ', '.join(rep['look_alikes'])]
    if rep.get('remaining'):
        r = rep['remaining']
        lines += ['', f'Misfit the final model leaves: {r["signal"]} {r["t_start_ms"]} to '
                  f'{r["t_end_ms"]} ms ({r["signature"]}).']
    disc = rep.get('discrepancy') or {}
    lines += ['', '## Discrepancy', '', 'RMS of the final model\'s residual, in noise units (1 = '
              'at the noise of the condition means): '
              + ', '.join(f'{k} {v:.2f}' for k, v in disc.items()) + '.']
    cal = rep.get('calibration') or {}
    if cal:
        lines += ['', '## Calibration (device and sensors)', '', '| constant | value (SI) | sd | '
                  'source |', '|---|---|---|---|']
        lines += [f'| {k} | {v["value"]:.5g} | {_num(v["sd"])} | {v["source"]} |'
                  for k, v in cal.items()]
    return '\n'.join(lines) + '\n'


def _num(x) -> str:
    return '-' if x is None else f'{x:.4g}'


def figures(d: Diagnosis, out_dir: pathlib.Path) -> list[pathlib.Path]:
    """Overlay before/after and a residual map (time x condition) as PNG."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    out_dir.mkdir(parents=True, exist_ok=True)
    loc = d.location
    signal = loc.signal if loc else 'force_n'
    after = (d.final if d.final is not None else d.chosen.fit) if d.chosen else None
    unit = {'force_n': ('N', 1.0), 'position_m': ('mm', 1e3), 'velocity_m_s': ('m/s', 1.0)}
    u, k = unit[signal]
    show = d.data[:4] if not loc else [cd for cd in d.data
                                       if cd.condition.label in loc.conditions[:4]]
    fig, axs = plt.subplots(1, len(show), figsize=(4.2 * len(show), 3.6), squeeze=False)
    for ax, cd in zip(axs[0], show):
        i = d.data.index(cd)
        t = cd.t_s * 1e3
        m, sd = cd.mean(signal) * k, cd.spread(signal) * k
        ax.fill_between(t, m - sd, m + sd, color='0.85', label='recordings, mean +- SD')
        ax.plot(t, m, 'k', lw=1)
        ax.plot(t, d.baseline.prediction[i][signal] * k, 'C3', label='baseline refit')
        if after is not None:
            ax.plot(t, after.prediction[i][signal] * k, 'C0--',
                    label=f'+ {d.chosen.mechanism.name}')
        if loc:
            ax.axvspan(loc.t_start_s * 1e3, loc.t_end_s * 1e3, color='C1', alpha=0.15)
        ax.set(title=cd.condition.label, xlabel='time from release [ms]',
               ylabel=f'{SIGNAL_WORDS[signal]} [{u}]')
    axs[0][0].legend(fontsize=7)
    fig.tight_layout()
    p1 = out_dir / 'overlay.png'
    fig.savefig(p1, dpi=100)
    plt.close(fig)
    grid, z = loc_mod.z_maps(d.data, d.baseline.prediction)[signal]
    fig, axs = plt.subplots(1, 2 if after else 1, figsize=(11 if after else 6, 4), squeeze=False)
    panels = [('baseline refit', d.baseline.prediction)]
    if after:
        panels.append((f'+ {d.chosen.mechanism.name}', after.prediction))
    for ax, (title, pred) in zip(axs[0], panels):
        g, zz = loc_mod.z_maps(d.data, pred)[signal]
        im = ax.imshow(zz, aspect='auto', cmap='RdBu_r', vmin=-6, vmax=6,
                       extent=[g[0] * 1e3, g[-1] * 1e3, len(d.data) - 0.5, -0.5])
        ax.set_yticks(range(len(d.data)), [cd.condition.label for cd in d.data], fontsize=6)
        ax.set(title=f'{SIGNAL_WORDS[signal]} residual / noise floor: {title}',
               xlabel='time from release [ms]')
        fig.colorbar(im, ax=ax)
    fig.tight_layout()
    p2 = out_dir / 'residual_map.png'
    fig.savefig(p2, dpi=100)
    plt.close(fig)
    return [p1, p2]


def write(d: Diagnosis, json_path=None, out_dir=None, with_figures=True) -> dict:
    rep = as_dict(d)
    if json_path:
        pathlib.Path(json_path).write_text(json.dumps(rep, indent=2, default=_jsonable))
    if out_dir:
        out_dir = pathlib.Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / 'report.md').write_text(markdown(rep) + effects_markdown(rep))
        if with_figures:
            figures(d, out_dir)
    return rep


def _jsonable(x):
    if isinstance(x, (np.floating, np.integer, np.bool_)):
        return x.item()
    raise TypeError(type(x))
