"""
Reconstruct the parameters the seed text does not give, the paper's way (Nelder-Mead).

The paper tuned seven parameters within physiological bounds against the experiments; the
appendix tables with its results, and the morphometric and device tables, are missing from
the seed text.  This script fits every parameter of kind 'tuned' or 'reconstructed' (with
non-degenerate bounds and not marked "not fitted") to the numbers the paper reports (claims
R1-R14, each error scaled by its tolerance), and writes model/data/reconstructed.json.

Run:  python -m jaw_sim_pkg.fitting.reconstruct [--maxfev N] [--seed S] [--from-start] [--out F]
The result is deterministic for a given seed and start: Nelder-Mead from the current registry
(the previous fit; with --from-start, from the starting values in parameters.py), then
restarts from seeded perturbations of the best point.  The JSON records the chain of runs.
The committed values came from `--from-start --seed 0 --maxfev 4000 --restarts 3`
followed by `--seed 1 --maxfev 5000 --restarts 4`.
"""

from __future__ import annotations

import argparse
import datetime
import json
import sys
import time

import numpy as np
from scipy.optimize import minimize

from ..model.conditions import ConditionError
from ..model.parameters import (INDEX, RECONSTRUCTED_FILE, REGISTRY, TUNABLE, defaults,
                                starting_values)
from ..reproduce import claims as claims_mod
from .bounded import to_bounded, to_unbounded

FIT_NAMES = tuple(n for n in TUNABLE if 'not fitted' not in REGISTRY[n].provenance)
OBJECTIVE_IDS = ('R1', 'R2', 'R3', 'R4', 'R5', 'R6', 'R7', 'R8', 'R9', 'R10', 'R11', 'R12',
                 'R13', 'R14')


def objective_terms(params) -> list:
    return [c for c in claims_mod.compute(params)
            if c.id.rstrip('abcdef') in OBJECTIVE_IDS]


def cost(params) -> float:
    """Sum of squared claim errors in units of their tolerance (nan counts as 5 tolerances)."""
    try:
        terms = objective_terms(params)
    except (ConditionError, RuntimeError):
        return 1e6
    s = 0.0
    for c in terms:
        pairs = c.ends or ((c.paper, c.model),)
        for paper, model in pairs:
            e = (model - paper) / c.tolerance if np.isfinite(model) else 5.0
            s += min(e * e, 100.0)
    return s


def fit(maxfev=3000, seed=0, restarts=2, verbose=True, from_start=False):
    base = starting_values() if from_start else defaults()
    idx = np.array([INDEX[n] for n in FIT_NAMES])
    lo = np.array([REGISTRY[n].lower for n in FIT_NAMES])
    hi = np.array([REGISTRY[n].upper for n in FIT_NAMES])

    def f(z):
        p = base.copy()
        p[idx] = to_bounded(z, lo, hi)
        return cost(p)

    rng = np.random.default_rng(seed)
    z_best = to_unbounded(base[idx], lo, hi)
    c_best = f(z_best)
    t0 = time.time()
    if verbose:
        print(f'start cost {c_best:.3f}', flush=True)
    for r in range(restarts + 1):
        z0 = z_best if r == 0 else z_best + rng.normal(0.0, 0.3, z_best.size)
        res = minimize(f, z0, method='Nelder-Mead',
                       options={'maxfev': maxfev // (restarts + 1), 'xatol': 1e-4,
                                'fatol': 1e-6, 'adaptive': True})
        if res.fun < c_best:
            z_best, c_best = res.x, res.fun
        if verbose:
            print(f'round {r}: cost {res.fun:.3f} (best {c_best:.3f}), {res.nfev} evaluations, '
                  f'{time.time() - t0:.0f} s', flush=True)
    p = base.copy()
    p[idx] = to_bounded(z_best, lo, hi)
    return p, c_best


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--maxfev', type=int, default=3000)
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--restarts', type=int, default=2)
    ap.add_argument('--from-start', action='store_true',
                    help='start from the starting values, not from the previous fit')
    ap.add_argument('--out', default=str(RECONSTRUCTED_FILE))
    a = ap.parse_args(argv)
    previous = (json.loads(RECONSTRUCTED_FILE.read_text()).get('runs', [])
                if RECONSTRUCTED_FILE.exists() and not a.from_start else [])
    p, c = fit(a.maxfev, a.seed, a.restarts, from_start=a.from_start)
    values = {n: float(p[INDEX[n]]) for n in FIT_NAMES}
    doc = {'method': 'Nelder-Mead (adaptive) in logit-mapped bounds, claims R1-R14 scaled by '
                     'their tolerances', 'seed': a.seed, 'maxfev': a.maxfev,
           'restarts': a.restarts, 'cost': c,
           'date': datetime.date.today().isoformat(),
           'runs': previous + [{'seed': a.seed, 'maxfev': a.maxfev, 'restarts': a.restarts,
                                'from_start': a.from_start, 'cost': c}],
           'values': values}
    with open(a.out, 'w') as fh:
        json.dump(doc, fh, indent=2)
        fh.write('\n')
    for n, v in values.items():
        print(f'{n:32s} {v:.6g} {REGISTRY[n].unit}')
    print(f'cost {c:.3f}; written to {a.out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
