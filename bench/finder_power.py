"""
Blind benchmark of the mismatch finder, family by family (issue 11).

Families (each with its own table):

  a  single library effects (physiology and model-form), magnitude drawn inside bins
  b  two effects at once
  c  variant truth models (``diagnosis.variants``) with nothing hidden
  d  a variant plus an effect
  e  sets recorded by ``experiment`` (the rig's lockstep, offline) with nothing hidden
  f  out-of-library plug-ins (``examples/``, ``tests/plugins/``) hidden, their files not given
  g  an independent implementation: several variants at once (issue 11's first measurement:
     another tendon law, a damped suspension, other device and end-stop constants, tendon
     rest lengths +20 %), with nothing hidden and with one effect

Per set: what was hidden (the answer key), what the finder said (verdict, accepted
mechanisms in order), the residual in each accepted mechanism's window over its noise floor,
and whether each hidden value lies within the reported 1 sd (coverage); in the JSON also each
round's candidates (screened and refitted BIC gain, refitted or not, the screening start the
refit began from: what the selection's rules rest on).  Summary per family:
identification rate (every hidden effect named, nothing else physiological), confident wrong
physiological names, false alarms, coverage, time per set.  Not a test: minutes to hours.

    python bench/finder_power.py [--families a,b,c,d,e,f,g] [--seeds 2] [--items N]
                                 [--protocol small|standard] [--out bench/out/finder.json]
                                 [--scheduler ADDRESS|local|none] [--workers 2]

The sets run as a sweep (``jaw_sim_pkg.sweep``): on a local cluster of ``--workers``
processes by default, on a running dask scheduler, or serially (``--scheduler none``); each
set's result is kept in ``<out>.tasks/`` as it completes, so a rerun of the same command
resumes.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import pathlib
import subprocess
import sys
import tempfile
import time

import numpy as np
from scipy.stats import beta

from jaw_sim_pkg import sweep
from jaw_sim_pkg.analysis.bags import read_trials
from jaw_sim_pkg.diagnosis import explain
from jaw_sim_pkg.diagnosis.dataset import group
from jaw_sim_pkg.diagnosis.refit import fit
from jaw_sim_pkg.diagnosis.report import round_entry
from jaw_sim_pkg.diagnosis.synth import Protocol, synthesize
from jaw_sim_pkg.diagnosis.variants import INDEPENDENT_IMPLEMENTATION, VARIANTS
from jaw_sim_pkg.mechanisms import LIBRARY, load_plugin

ROOT = pathlib.Path(__file__).resolve().parents[1]
PROTOCOLS = {
    'small': Protocol(fstarts_n=(40.0, 100.0), mouth_openings_m=(0.0245, 0.0335),
                      travels_m=(0.0037,), subjects=2, repeats=2),
    'standard': Protocol(),
}
EFFECTS = [m.name for m in LIBRARY.values() if m.kind != 'calibration']
PHYSIOLOGY = {m.name for m in LIBRARY.values() if m.kind == 'physiology'}
PAIRS = [('unloading_reflex', 'hyoid_mobility'), ('force_history', 'viscoelastic_suspension'),
         ('activation_dynamics', 'short_range_stiffness'),
         ('unloading_reflex', 'viscoelastic_suspension')]
IMPLEMENTATION_EFFECTS = (None, 'unloading_reflex', 'hyoid_mobility')
PLUGINS = ['examples/tongue_pressure.py', 'examples/closer_drive_drift.py',
           'examples/opener_late_reflex.py', 'examples/bar_friction_step.py',
           'tests/plugins/contact_pulse.py',
           # the hooks that see the state, the sensors and the trial (issue 12)
           'examples/hinge_viscous_friction.py', 'examples/opener_stretch_reflex.py',
           'examples/physiological_tremor.py', 'examples/strain_gauge_drift.py']


def runs_of(family: str, seeds: int, items: int | None = None) -> list[dict]:
    """The sets of one family: {family, mechanisms, magnitudes, variants, seed, plugin}."""
    rng = np.random.default_rng([ord(family), 11])
    out = []
    if family == 'a':
        for m in EFFECTS:
            for s in range(seeds):
                out.append({'mechanisms': [m], 'magnitudes': [float(rng.uniform(0.5, 1.0))]})
    elif family == 'b':
        for pair in PAIRS:
            for s in range(seeds):
                out.append({'mechanisms': list(pair),
                            'magnitudes': [float(x) for x in rng.uniform(0.5, 1.0, 2)]})
    elif family == 'c':
        for v in VARIANTS:
            for s in range(seeds):
                out.append({'mechanisms': [], 'variants': {v: VARIANTS[v].default}})
    elif family == 'd':
        names = list(VARIANTS)
        for m in ('unloading_reflex', 'hyoid_mobility', 'activation_dynamics'):
            for s in range(seeds):
                v = names[int(rng.integers(len(names)))]
                out.append({'mechanisms': [m], 'magnitudes': [float(rng.uniform(0.5, 1.0))],
                            'variants': {v: VARIANTS[v].default}})
    elif family == 'e':
        for s in range(seeds):
            out.append({'mechanisms': [], 'experiment': True})
    elif family == 'f':
        for p in PLUGINS:
            for s in range(seeds):
                out.append({'mechanisms': [], 'plugin': p,
                            'magnitudes': [float(rng.uniform(0.5, 1.0))]})
    elif family == 'g':
        variants = {v: VARIANTS[v].default for v in INDEPENDENT_IMPLEMENTATION}
        for m in IMPLEMENTATION_EFFECTS:
            for s in range(seeds):
                out.append({'mechanisms': [m] if m else [], 'variants': dict(variants),
                            **({'magnitudes': [float(rng.uniform(0.5, 1.0))]} if m else {})})
    if items is not None:
        out = out[:items * seeds]
    for k, r in enumerate(out):
        r.update(family=family, seed=1000 * (ord(family) - 96) + k)
        r.setdefault('variants', {})
    return out


def _experiment_data(seed: int, proto: Protocol):
    """An experiment set (the rig's lockstep offline, noise on) read back from its bags."""
    with tempfile.TemporaryDirectory() as tmp:
        cmd = ['experiment', '--out', tmp, '--subjects', str(proto.subjects), '--repeats',
               str(proto.repeats), '--seed', str(seed), '--quiet',
               '--calibration-repeats', str(proto.calibration_repeats),
               '--fstart', *[f'{f:g}' for f in proto.fstarts_n],
               '--mouth-opening', *[f'{m * 1e3:g}' for m in proto.mouth_openings_m],
               '--travel', *[f'{t * 1e3:g}' for t in proto.travels_m],
               '--scheduler', 'none']      # this set is one task of the sweep already
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode != 0:
            raise RuntimeError(f'experiment failed: {r.stderr.strip()[-300:]}')
        return group(read_trials(tmp)), {'mechanisms': [], 'variants': {}, 'source':
                                         'experiment (offline lockstep)'}


def run_one(spec: dict, proto: Protocol) -> dict:
    """Synthesize (or record) one set, diagnose it blind, score it against its answer key."""
    t0 = time.time()
    if spec.get('experiment'):
        data, answer = _experiment_data(spec['seed'], proto)
        hidden = []
    else:
        plugin = load_plugin(ROOT / spec['plugin']) if spec.get('plugin') else None
        mechs = [plugin.name] if plugin else spec['mechanisms']
        trials, answer = synthesize(mechs or None, spec['seed'], spec.get('magnitudes'), proto,
                                    plugin, spec['variants'])
        data = group(trials)
        hidden = answer['mechanisms']
    d = explain.diagnose(data)
    named = [c.mechanism.name for c in d.accepted]
    truth = [h['name'] for h in hidden if h['name'] in LIBRARY]
    covered, n_values, sizes = 0, 0, []
    for c in d.accepted:
        h = next((h for h in hidden if h['name'] == c.mechanism.name), None)
        if h is None:
            continue
        # the final model's values (every accepted effect in it), as the report gives them
        f = d.final if d.final is not None and c.mechanism in d.final.mechanisms else c.fit
        for k, v in h['values'].items():
            sd = f.uncertainty.get(k, np.nan)
            if np.isfinite(sd) and c.mechanism.parameters[0].name == k:
                n_values += 1
                covered += abs(f.values[k] - v) <= sd
                sizes.append({'name': k, 'truth': v, 'fitted': f.values[k], 'sd': sd})
    ratios = [c.window_rms / c.window_floor for c in d.accepted if c.window_floor > 0]
    oracle = oracle_gain(d, [h for h in hidden if h['name'] in LIBRARY])
    # what the final model leaves: chi-square per residual, rms per signal in noise units
    final = d.final if d.final is not None else d.baseline
    return {**spec, 'verdict': d.verdict, 'named': named, 'truth': truth, 'oracle_dbic': oracle,
            'identified': bool(truth) and set(truth) <= set(named)
            and not (set(named) - set(truth)) & PHYSIOLOGY,
            'wrong_physiology': sorted((set(named) - set(truth)) & PHYSIOLOGY),
            'covered': covered, 'n_values': n_values, 'sizes': sizes, 'window_ratios': ratios,
            'final_chi2_per_residual': final.chi2 / final.n_residuals,
            'discrepancy': explain.discrepancy(d.data, final),
            'remaining': d.remaining.as_dict() if d.remaining is not None else None,
            'rounds': [[round_entry(c) for c in r] for r in d.rounds], 'seconds': time.time() - t0}


def oracle_gain(d: explain.Diagnosis, hidden: list[dict]) -> float:
    """
    What the least identifiable hidden library mechanism adds to the truth (nan if none).

    The hidden mechanisms are refitted together from their true values (the subject's from the
    finder's baseline and from the registry, the better kept); then each is dropped in turn
    and the rest refitted from there.  The smallest BIC cost of a drop says whether every
    hidden effect can be identified at all in this protocol and noise (under
    ``explain.MIN_DELTA_BIC`` no finder may name it), as against the finder's
    search failing to reach the truth's basin.  For one effect it is the truth's gain over the
    baseline.
    """
    if not hidden:
        return float('nan')
    base = d.baseline
    mechs = [LIBRARY[h['name']] for h in hidden]
    truth = {k: v for h in hidden for k, v in h['values'].items()}
    # from the baseline's subject values and from the registry's (the subjects' centre): the
    # baseline's have absorbed part of the hidden effects and can hold a joint fit far off
    full = min((fit(d.data, mechs, start=start, free=explain.base_free(base),
                    values={**base.values, **truth}, reuse=base)
                for start in (base.params, None)), key=lambda f: f.bic())
    costs = []
    for m in mechs:
        rest = [q for q in mechs if q is not m]
        names = {q.name for q in m.parameters}
        keep = {k: v for k, v in full.values.items() if k not in names}
        f = fit(d.data, rest or None, start=full.params, free=explain.base_free(base),
                values=keep, reuse=full)
        f = f if f.bic() < base.bic() else base
        costs.append(f.bic() - full.bic())
    return float(min(costs))


def set_id(spec: dict, protocol: str) -> str:
    """Task id of one set: its family and seed, and a digest of what it runs (resume key)."""
    digest = hashlib.sha256(json.dumps([spec, protocol], sort_keys=True).encode()).hexdigest()
    return f'{spec["family"]}-{spec["seed"]}-{digest[:10]}'


def _upper95(k, n):
    """One-sided 95 % upper confidence bound of a rate k/n (Clopper-Pearson)."""
    return 1.0 if k >= n else float(beta.ppf(0.95, k + 1, n - k))


FAMILY_TITLES = {'a': 'single effects', 'b': 'two effects at once',
                 'c': 'variant truth models, nothing hidden', 'd': 'a variant plus an effect',
                 'e': 'experiment sets, nothing hidden', 'f': 'out-of-library plug-ins',
                 'g': 'an independent implementation (five variants at once)'}


def _oracle_cell(r: dict) -> str:
    x = r.get('oracle_dbic', np.nan)
    return '-' if not np.isfinite(x) else f'{x:.0f}'


def report(results: list[dict]) -> str:
    """One table per family, then the overall coverage and time."""
    lines = []
    for fam in sorted({r['family'] for r in results}):
        rs = [r for r in results if r['family'] == fam]
        lines += [f'## ({fam}) {FAMILY_TITLES[fam]}', '',
                  '| set | hidden | variants | verdict | named | identified | oracle dBIC | s |',
                  '|---|---|---|---|---|---|---|---|']
        for r in rs:
            hid = ', '.join(r['truth'] or ([r['plugin'].split('/')[-1]] if r.get('plugin')
                                           else ['-']))
            var = ', '.join(f'{k}={v:g}' for k, v in r['variants'].items()) or '-'
            lines.append(f'| {r["seed"]} | {hid} | {var} | {r["verdict"]} | '
                         f'{", ".join(r["named"]) or "-"} | '
                         f'{"yes" if r["identified"] else "no" if r["truth"] else "-"} | '
                         f'{_oracle_cell(r)} | {r["seconds"]:.0f} |')
        with_truth = [r for r in rs if r['truth']]
        wrong = [r for r in rs if r['wrong_physiology']]
        lines.append('')
        if with_truth:
            k = sum(r['identified'] for r in with_truth)
            lines.append(f'Identified: {k} of {len(with_truth)} ({k / len(with_truth):.0%}; '
                         'target >= 90 % for a, b, d)')
            able = [r for r in with_truth
                    if r.get('oracle_dbic', np.nan) >= explain.MIN_DELTA_BIC]
            if able:
                k = sum(r['identified'] for r in able)
                lines.append(f'Identified among the identifiable sets (every hidden effect adds '
                             f'>= {explain.MIN_DELTA_BIC:g} BIC): {k} of {len(able)} '
                             f'({k / len(able):.0%})')
        k = len(wrong)
        lines.append(f'Wrong physiological names: {k} of {len(rs)} (95 % upper bound '
                     f'{_upper95(k, len(rs)):.0%}; target <= 5 % for c, e, f)')
        if not with_truth:
            fa = sum(r['verdict'] == 'missing_physics' for r in rs)
            lines.append(f'Sets given a mechanism: {fa} of {len(rs)}; `unexplained`: '
                         f'{sum(r["verdict"] == "unexplained" for r in rs)}')
        ratios = [x for r in rs for x in r['window_ratios']]
        if ratios:
            lines.append(f'Window residual / noise floor of accepted mechanisms: median '
                         f'{np.median(ratios):.2f}, max {np.max(ratios):.2f} (target <= 1.5)')
        lines.append('')
    n = sum(r['n_values'] for r in results)
    c = sum(r['covered'] for r in results)
    if n:
        lines.append(f'1-sd coverage of the hidden size parameters: {c} of {n} ({c / n:.0%}; '
                     'target 60-75 %)')
    secs = [r['seconds'] for r in results]
    lines.append(f'Time per set: median {np.median(secs):.0f} s, max {np.max(secs):.0f} s')
    return '\n'.join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    ap.add_argument('--families', default='a,b,c,d,e,f,g')
    ap.add_argument('--seeds', type=int, default=2, help='sets per item of each family')
    ap.add_argument('--items', type=int, default=None,
                    help='at most this many items (effects, pairs, variants...) per family')
    ap.add_argument('--protocol', choices=list(PROTOCOLS), default='small')
    ap.add_argument('--out', default='bench/out/finder.json')
    sweep.add_scheduler_argument(ap)
    a = ap.parse_args(argv)
    proto = PROTOCOLS[a.protocol]
    fams = [f.strip() for f in a.families.split(',') if f.strip()]
    bad = [f for f in fams if f not in FAMILY_TITLES]
    if bad:
        print(f'finder_power: unknown family {bad[0]!r}; known: {", ".join(FAMILY_TITLES)}',
              file=sys.stderr)
        return 2
    runs = [r for f in fams for r in runs_of(f, a.seeds, a.items)]
    out = pathlib.Path(a.out)
    store = sweep.PickleStore(out.with_name(out.name + '.tasks'))
    sweep.ship_by_value(sys.modules[__name__])

    def said(done, total, task_id):
        r = store.load(task_id)
        print(f'[{done}/{total}] ({r["family"]}) hidden {r["truth"] or "-"} '
              f'{r["variants"] or ""} -> {r["verdict"]} {r["named"]} ({r["seconds"]:.0f} s)',
              flush=True)
    t_start = time.time()
    try:
        done = sweep.run([sweep.Task(set_id(spec, a.protocol), run_one,
                                     {'spec': spec, 'proto': proto}) for spec in runs],
                         store, scheduler=a.scheduler, workers=a.workers, progress=said)
    except sweep.SweepError as error:
        print(f'finder_power: {error}', file=sys.stderr)
        return 2
    results = list(done.values())
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=1, default=float))
    print(report(results))
    print(f'total {time.time() - t_start:.0f} s; results in {out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
