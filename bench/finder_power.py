"""
Blind benchmark of the mismatch finder on concealed-effect sets (issue 6, item 7).

For every library mechanism, sets are synthesized at several magnitudes (fractions of the
mechanism's physiological range) and seeds, plus null sets; the finder runs blind on each.
Prints the confusion matrix (truth x verdict/mechanism), the false-alarm rate on null sets,
the identification rate per magnitude (power curve) with the smallest magnitude identified
in >= 90 % of the sets, and the refit residual in the located window relative to the noise
floor.  Not a test: it takes minutes to hours depending on the options.

    python bench/finder_power.py [--seeds 5] [--magnitudes 0.25 0.5 0.75 1.0] [--null 20]
                                 [--protocol standard|small] [--out bench/out/finder.json]
"""

from __future__ import annotations

import argparse
import collections
import json
import pathlib
import sys
import time

import numpy as np

from jaw_sim_pkg.diagnosis import explain
from jaw_sim_pkg.diagnosis.dataset import group
from jaw_sim_pkg.diagnosis.synth import Protocol, synthesize
from jaw_sim_pkg.mechanisms import LIBRARY

PROTOCOLS = {
    'small': Protocol(fstarts_n=(40.0, 100.0), mouth_openings_m=(0.0245, 0.0335),
                      travels_m=(0.0037,), subjects=2, repeats=2),
    'standard': Protocol(),
}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    ap.add_argument('--seeds', type=int, default=5)
    ap.add_argument('--magnitudes', type=float, nargs='+', default=[0.25, 0.5, 0.75, 1.0],
                    help='upper edges of magnitude bins; each set draws its magnitude '
                         'uniformly inside its bin (seeded), never on a grid the finder knows')
    ap.add_argument('--null', type=int, default=20, help='number of null sets')
    ap.add_argument('--protocol', choices=list(PROTOCOLS), default='standard')
    ap.add_argument('--mechanisms', nargs='+', default=list(LIBRARY))
    ap.add_argument('--out', default='bench/out/finder.json')
    a = ap.parse_args(argv)
    proto = PROTOCOLS[a.protocol]
    runs = [('none', 0.0, 1000 + s) for s in range(a.null)]
    edges = [0.0] + sorted(a.magnitudes)
    runs += [(m, i, 100 * i + s) for m in a.mechanisms for i in range(len(edges) - 1)
             for s in range(a.seeds)]
    results = []
    t_start = time.time()
    for k, (mech, bin_, seed) in enumerate(runs):
        t0 = time.time()
        if mech == 'none':
            mag = 0.0
        else:
            lo, hi = edges[bin_], edges[bin_ + 1]
            mag = float(np.random.default_rng([seed, 7]).uniform(lo, hi))
        trials, answer = synthesize(mech, seed, mag, proto)
        d = explain.diagnose(group(trials))
        called = d.chosen.mechanism.name if d.chosen else d.verdict
        ratio = (d.chosen.window_rms / d.chosen.window_floor) if d.chosen else float('nan')
        results.append({'truth': mech, 'magnitude': mag, 'bin': bin_, 'seed': seed,
                        'verdict': d.verdict,
                        'called': called, 'detected_by': d.detected_by,
                        'window_ratio': ratio, 'seconds': time.time() - t0})
        print(f'[{k + 1}/{len(runs)}] {mech:24s} m={mag:.2f} seed={seed:4d} -> {called:24s} '
              f'({time.time() - t0:.0f} s)', flush=True)
    out = pathlib.Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=1))
    print(report(results, a.mechanisms, edges))
    print(f'total {time.time() - t_start:.0f} s; results in {out}')
    return 0


def _upper95(k, n):
    """One-sided 95 % upper confidence bound of a rate k/n (Clopper-Pearson)."""
    from scipy.stats import beta
    return 1.0 if k >= n else float(beta.ppf(0.95, k + 1, n - k))


def report(results, mechanisms, edges) -> str:
    cols = ['match', 'unexplained'] + list(LIBRARY)
    conf = collections.defaultdict(collections.Counter)
    for r in results:
        conf[r['truth']][r['called']] += 1
    lines = ['## Confusion matrix (rows: concealed; columns: what the finder said)', '',
             '| concealed | ' + ' | '.join(cols) + ' |', '|---' * (len(cols) + 1) + '|']
    for truth in ['none'] + list(mechanisms):
        lines.append(f'| {truth} | ' + ' | '.join(str(conf[truth][c]) for c in cols) + ' |')
    nulls = [r for r in results if r['truth'] == 'none']
    if nulls:
        n_fa = sum(r['verdict'] != 'match' for r in nulls)
        lines += ['', f'False alarms on null sets: {n_fa} of {len(nulls)} '
                  f'({n_fa / len(nulls):.0%}; target <= 10 %; 95 % upper bound '
                  f'{_upper95(n_fa, len(nulls)):.0%})']
    bins = [f'{edges[i]:g}-{edges[i + 1]:g}' for i in range(len(edges) - 1)]
    lines += ['', '## Identification rate against magnitude (power curve)', '',
              'Magnitude: fraction of the mechanism\'s physiological range, drawn uniformly '
              'inside each bin.', '',
              '| mechanism | ' + ' | '.join(bins)
              + ' | identified >= 90 % from | upper half (>= 0.5) |',
              '|---' * (len(bins) + 3) + '|']
    for mech in mechanisms:
        rates = []
        for i in range(len(bins)):
            rs = [r for r in results if r['truth'] == mech and r['bin'] == i]
            rates.append(np.mean([r['called'] == mech for r in rs]) if rs else np.nan)
        # the lowest bin from which on every bin is identified >= 90 % of the time
        ok = [edges[i] for i in range(len(bins))
              if np.isfinite(rates[i]) and all(rate >= 0.9 for rate in rates[i:])]
        upper = [r for r in results if r['truth'] == mech and r['magnitude'] >= 0.5]
        up = np.mean([r['called'] == mech for r in upper]) if upper else np.nan
        n_up = sum(r['called'] == mech for r in upper)
        frm = f'{min(ok):g}' if ok else 'never'
        lines.append(f'| {mech} | ' + ' | '.join(f'{x:.0%}' for x in rates)
                     + f' | {frm} | {up:.0%} ({n_up}/{len(upper)}) |')
    wrong = [r for r in results if r['verdict'] == 'missing_physics'
             and r['called'] != r['truth']]
    lines += ['', f'Confident wrong names (missing_physics naming another mechanism, null sets '
              f'included): {len(wrong)} of {len(results)}']
    ratios = [r['window_ratio'] for r in results if r['called'] == r['truth']]
    if ratios:
        lines += ['', f'Refit residual in the located window / noise floor (correct calls): '
                  f'median {np.median(ratios):.2f}, max {np.max(ratios):.2f} (target <= 1.5)']
    secs = [r['seconds'] for r in results]
    lines.append(f'Diagnosis time per set: median {np.median(secs):.0f} s, '
                 f'max {np.max(secs):.0f} s')
    return '\n'.join(lines)


if __name__ == '__main__':
    sys.exit(main())
