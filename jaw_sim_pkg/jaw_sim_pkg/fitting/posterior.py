"""
Posterior of the reconstructed parameters of the ``paper`` set (emcee), with a modest budget.

Likelihood: each fit-group claim's error in units of its tolerance is taken as one standard
deviation (the tolerance is how precisely the paper states the number), so
log L = -cost / 2 with ``reconstruct.cost``; the prior is flat within the registry bounds.
The ensemble (affine-invariant stretch moves, Goodman and Weare 2010) starts in a small ball
around the Nelder-Mead point.  Written to model/data/paper_posterior.json: the budget
(walkers, steps, burn-in, evaluations, wall time), acceptance, the 5/50/95 % quantiles of each
parameter and a thinned set of draws from which ``reproduce`` computes prediction bands,
and the evaluations that failed (``reconstruct.Failures``: simulations the model could not
run, claims it could not compute).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from ..model.parameters import DATA_DIR, INDEX, fitted_names, parameter_set, set_values
from .reconstruct import Failures, cost

POSTERIOR_FILE = DATA_DIR / 'paper_posterior.json'


def sample(walkers=24, steps=120, burn=60, draws=40, seed=0, verbose=True) -> dict:
    """Run emcee on the ``paper`` set's fitted parameters; return the JSON document."""
    import emcee  # local: optional, only sampling needs it (posterior's readers do not)

    names = fitted_names('paper')
    base = set_values('paper')
    idx = np.array([INDEX[n] for n in names])
    reg = parameter_set('paper')        # the set's bounds (model.parameters.PAPER_BOUNDS)
    lo = np.array([reg[n].lower for n in names])
    hi = np.array([reg[n].upper for n in names])
    failures = Failures()

    def log_prob(x):
        if np.any(x <= lo) or np.any(x >= hi):
            return -np.inf
        p = base.copy()
        p[idx] = x
        return -0.5 * cost(p, 'paper', failures)

    rng = np.random.default_rng(seed)
    x0 = base[idx]
    width = 0.01 * (hi - lo)
    start = np.clip(x0 + width * rng.standard_normal((walkers, idx.size)), lo + 1e-3 * width,
                    hi - 1e-3 * width)
    t0 = time.time()
    sampler = emcee.EnsembleSampler(walkers, idx.size, log_prob)
    sampler.random_state = np.random.RandomState(seed).get_state()
    sampler.run_mcmc(start, steps, progress=False)
    wall = time.time() - t0
    chain = sampler.get_chain(discard=burn, flat=True)
    q = np.percentile(chain, [5, 50, 95], axis=0)
    pick = rng.choice(chain.shape[0], size=min(draws, chain.shape[0]), replace=False)
    doc = {
        'method': 'emcee EnsembleSampler (stretch move), flat prior within the registry '
                  'bounds, log L = -cost/2 over the fit-group claims (tolerance = 1 SD)',
        'walkers': walkers, 'steps': steps, 'burn_in': burn, 'seed': seed,
        'evaluations': walkers * steps, 'wall_s': round(wall, 1),
        'acceptance': float(np.mean(sampler.acceptance_fraction)),
        'failed_evaluations': failures.to_json(),
        'names': list(names),
        'quantiles': {n: {'q05': float(q[0, i]), 'q50': float(q[1, i]), 'q95': float(q[2, i]),
                          'at_fit': float(x0[i])} for i, n in enumerate(names)},
        'draws': chain[pick].tolist(),
    }
    if verbose:
        print(f'{walkers} walkers x {steps} steps ({walkers * steps} evaluations), {wall:.0f} s, '
              f'acceptance {doc["acceptance"]:.2f}; {failures.text()}')
    return doc


def load() -> dict | None:
    """Return the committed posterior document, or None if there is none."""
    return json.loads(POSTERIOR_FILE.read_text()) if POSTERIOR_FILE.exists() else None


def draw_vectors(doc: dict) -> np.ndarray:
    """Full parameter vectors (draws x parameters) of the posterior draws."""
    base = set_values('paper')
    idx = [INDEX[n] for n in doc['names']]
    out = np.repeat(base[None, :], len(doc['draws']), axis=0)
    out[:, idx] = np.asarray(doc['draws'])
    return out


def main(argv=None) -> int:
    """Sample and write model/data/paper_posterior.json."""
    ap = argparse.ArgumentParser(
        prog='python -m jaw_sim_pkg.fitting.posterior',
        description='Sample the posterior of the paper set\'s reconstructed parameters (emcee) '
                    'and write model/data/paper_posterior.json.')
    ap.add_argument('--walkers', type=int, default=24, help='ensemble size; default 24')
    ap.add_argument('--steps', type=int, default=120, help='steps per walker; default 120')
    ap.add_argument('--burn', type=int, default=60, help='steps discarded; default 60')
    ap.add_argument('--draws', type=int, default=40,
                    help='draws kept for prediction bands; default 40')
    ap.add_argument('--seed', type=int, default=0, help='seed; default 0')
    a = ap.parse_args(argv)
    if a.burn >= a.steps:
        print(f'posterior: --burn {a.burn} must be below --steps {a.steps}', file=sys.stderr)
        return 2
    doc = sample(a.walkers, a.steps, a.burn, a.draws, a.seed)
    POSTERIOR_FILE.write_text(json.dumps(doc, indent=1) + '\n')
    for n, q in doc['quantiles'].items():
        print(f'{n:32s} {q["q50"]:.4g} [{q["q05"]:.4g}, {q["q95"]:.4g}] '
              f'{parameter_set("paper")[n].unit}')
    print(f'written to {POSTERIOR_FILE}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
