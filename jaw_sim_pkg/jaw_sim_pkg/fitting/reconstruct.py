"""
Reconstruct the parameters the seed text does not give, the paper's way (Nelder-Mead).

The paper tuned seven parameters within physiological bounds against the experiments; the
appendix tables with its results, and the morphometric and device tables, are missing from
the seed text.  Two parameter sets (``model.parameters.PARAMETER_SETS``):

* ``paper``: the paper's stated values fixed (its tuned results, 5.1 N Fopeners); fitted are
  only the values the lost tables held, to the claims of group ``fit`` (R1-R7, the numbers
  the paper's own model gave in Fig. 7 and 8) and nothing else, so that the held-out claims
  test the model (R9, the experiments' 100 N unloading, is held out since v2.1: see
  ``reproduce.claims``);
* ``reconstructed``: the earlier fit of fifteen values to R1-R14 (kept for comparison).

Each error is scaled by its claim's tolerance; the run writes model/data/<set>.json with the
method, seed, evaluations and wall time.  An evaluation the model cannot simulate costs
``FAILED_COST`` and a claim it cannot compute ``NAN_ERROR`` tolerances; both are counted
(``Failures``: in the result, the print-out and the run's ``failed_evaluations``).
Deterministic for a given seed and start: Nelder-Mead from the set's current values
(``--from-start``: the starting values in parameters.py), then restarts from seeded
perturbations of that first round's point, run as a sweep (``jaw_sim_pkg.sweep``:
``--scheduler``, a local cluster by default); the best of all rounds is kept, the same
whichever worker ran a restart.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import sys
import tempfile
import time
from typing import NamedTuple

import numpy as np
from scipy.optimize import minimize

from .. import sweep
from ..model.conditions import ConditionError
from ..model.parameters import (INDEX, PARAMETER_SETS, SET_FILES, fitted_in_file,
                                fitted_names, parameter_set, set_values, starting_values)
from ..reproduce import claims as claims_mod
from .bounded import to_bounded, to_unbounded

OBJECTIVE_IDS = {'paper': claims_mod.FIT_IDS,
                 'reconstructed': ('R1', 'R2', 'R3', 'R4', 'R5', 'R6', 'R7', 'R8', 'R9', 'R10',
                                   'R11', 'R12', 'R13', 'R14')}
NAN_ERROR = 5.0       # a claim the model cannot compute counts as 5 tolerances
MAX_TERM = 100.0      # one term is capped (10 tolerances squared) so one claim cannot rule
FAILED_COST = 1e6     # the cost of a parameter set the model cannot simulate


@dataclasses.dataclass
class Failures:
    """Evaluations of a fit that gave no number, counted so that a report can say so."""

    simulations: int = 0          # the model raised: the evaluation cost FAILED_COST
    nan_evaluations: int = 0      # evaluations in which a claim was NaN (NAN_ERROR each)
    nan_claims: dict = dataclasses.field(default_factory=dict)   # claim id -> NaN count
    first_error: str = ''         # what the first failed simulation raised

    def add(self, other: Failures) -> None:
        """Count ``other``'s failures too."""
        self.simulations += other.simulations
        self.nan_evaluations += other.nan_evaluations
        for k, n in other.nan_claims.items():
            self.nan_claims[k] = self.nan_claims.get(k, 0) + n
        self.first_error = self.first_error or other.first_error

    def text(self) -> str:
        """Return one line: how many failed and where ('no failed evaluations' if none)."""
        parts = []
        if self.simulations:
            parts.append(f'{self.simulations} failed simulations (cost {FAILED_COST:g}; '
                         f'first: {self.first_error})')
        if self.nan_evaluations:
            where = ', '.join(f'{k} x{n}' for k, n in sorted(self.nan_claims.items()))
            parts.append(f'{self.nan_evaluations} evaluations with claims the model could '
                         f'not compute ({NAN_ERROR:g} tolerances each: {where})')
        return '; '.join(parts) or 'no failed evaluations'

    def to_json(self) -> dict:
        """Return the record written beside the fit's result."""
        return dataclasses.asdict(self)


class Reconstruction(NamedTuple):
    """What ``fit`` returns."""

    params: np.ndarray            # the full parameter vector at the best point
    cost: float
    evaluations: int
    failures: Failures            # over all evaluations, every round


def residuals(params, set_name='paper', failures: Failures | None = None) -> np.ndarray:
    """
    Return claim errors in units of their tolerance, for the set's objective claims.

    A claim the model cannot compute (NaN) counts NAN_ERROR, and in ``failures`` if given.
    """
    ids = OBJECTIVE_IDS[set_name]
    out, nan_ids = [], []
    for c in claims_mod.compute(params):
        if c.id.rstrip('abcdef') not in ids:
            continue
        pairs = [(pe, me, te) for pe, me, te in c.ends] or [(c.paper, c.model, c.tolerance)]
        for paper, model, tol in pairs:
            if not np.isfinite(model):
                out.append(NAN_ERROR)
                nan_ids.append(c.id)
            elif c.relation == '<=':
                out.append(max(0.0, model - paper) / max(tol, 0.1 * abs(paper)))
            elif c.relation == '>=':
                out.append(min(0.0, model - paper) / max(tol, 0.1 * abs(paper)))
            elif c.relation == 'in':
                lo, hi = c.interval
                out.append((min(0.0, model - lo) + max(0.0, model - hi)) / tol)
            else:
                out.append((model - paper) / tol)
    if failures is not None and nan_ids:
        failures.nan_evaluations += 1
        for k in nan_ids:
            failures.nan_claims[k] = failures.nan_claims.get(k, 0) + 1
    return np.array(out)


def cost(params, set_name='paper', failures: Failures | None = None) -> float:
    """
    Sum of squared scaled errors, each capped at MAX_TERM (FAILED_COST if the model fails).

    ``failures``: counts the failed simulations and the NaN claims of this evaluation.
    """
    try:
        r = residuals(params, set_name, failures)
    except (ConditionError, RuntimeError) as error:
        if failures is not None:
            failures.simulations += 1
            failures.first_error = failures.first_error or f'{type(error).__name__}: {error}'
        return FAILED_COST
    return float(np.sum(np.minimum(r * r, MAX_TERM)))


def nelder_mead(set_name, base, z0, maxfev, lo, hi):
    """One round: (point, cost, evaluations, Failures) of Nelder-Mead from ``z0`` (a task)."""
    idx = np.array([INDEX[n] for n in fitted_names(set_name)])
    failures = Failures()

    def f(z):
        p = base.copy()
        p[idx] = to_bounded(z, lo, hi)
        return cost(p, set_name, failures)

    res = minimize(f, z0, method='Nelder-Mead',
                   options={'maxfev': maxfev, 'xatol': 1e-4, 'fatol': 1e-6, 'adaptive': True})
    return res.x, float(res.fun), int(res.nfev), failures


def fit(set_name='paper', maxfev=3000, seed=0, restarts=2, verbose=True, from_start=False,
        scheduler=sweep.SERIAL, workers=None) -> Reconstruction:
    """
    Return the seeded Nelder-Mead fit: parameter vector, cost, evaluations, failures.

    ``scheduler``, ``workers``: where the restarts run (``sweep.Engine``; default serially).
    """
    names = fitted_names(set_name)
    base = starting_values(set_name) if from_start else set_values(set_name)
    # a value the set's file does not hold yet (a new parameter) starts where a fresh fit would
    new = [INDEX[n] for n in names if n not in fitted_in_file(set_name)]
    base[new] = starting_values(set_name)[new]
    idx = np.array([INDEX[n] for n in names])
    reg = parameter_set(set_name)       # the set's bounds (model.parameters.PAPER_BOUNDS)
    lo = np.array([reg[n].lower for n in names])
    hi = np.array([reg[n].upper for n in names])
    count = [0]
    failures = Failures()

    def f(z):
        count[0] += 1
        p = base.copy()
        p[idx] = to_bounded(z, lo, hi)
        return cost(p, set_name, failures)

    rng = np.random.default_rng(seed)
    z_best = to_unbounded(base[idx], lo, hi)
    c_best = f(z_best)
    t0 = time.time()
    if verbose:
        print(f'{set_name}: {len(names)} parameters, start cost {c_best:.3f}', flush=True)
    budget = maxfev // (restarts + 1)

    def task(r, z0):
        return sweep.Task(f'round-{r}', nelder_mead,
                          {'set_name': set_name, 'base': base, 'z0': z0, 'maxfev': budget,
                           'lo': lo, 'hi': hi})
    with sweep.Engine(scheduler, workers) as engine, tempfile.TemporaryDirectory() as tmp:
        rounds = {}

        def said(done, total, task_id):
            rounds[task_id] = sweep.load(tmp, task_id)
            if verbose:
                print(f'{task_id.replace("-", " ")}: cost {rounds[task_id][1]:.3f}, '
                      f'{rounds[task_id][2]} evaluations, {time.time() - t0:.0f} s; '
                      f'{rounds[task_id][3].text()}', flush=True)
        engine.run([task(0, z_best)], tmp, progress=said)
        # the restarts start from seeded perturbations of round 0's point: independent of
        # each other, so they run at once and no result depends on which ended first
        z_first = rounds['round-0'][0]
        engine.run([task(r, z_first + rng.normal(0.0, 0.3, z_best.size))
                    for r in range(1, restarts + 1)], tmp, progress=said)
    for r in range(restarts + 1):
        z, c, nfev, round_failures = rounds[f'round-{r}']
        count[0] += nfev
        failures.add(round_failures)
        if c < c_best:
            z_best, c_best = z, c
    if verbose:
        print(f'best cost {c_best:.3f}; {failures.text()}', flush=True)
    p = base.copy()
    p[idx] = to_bounded(z_best, lo, hi)
    return Reconstruction(p, c_best, count[0], failures)


def at_bounds(values: dict, rel=0.01, set_name='paper') -> list:
    """Names whose value lies within ``rel`` of its range (the set's bounds) from a bound."""
    reg = parameter_set(set_name)
    out = []
    for n, v in values.items():
        lo, hi = reg[n].lower, reg[n].upper
        if min(v - lo, hi - v) <= rel * (hi - lo):
            out.append(n)
    return out


def main(argv=None) -> int:
    """Run the fit and write the set's data file."""
    ap = argparse.ArgumentParser(
        prog='python -m jaw_sim_pkg.fitting.reconstruct',
        description='Fit the parameters the paper does not state (seeded Nelder-Mead within '
                    'the registry bounds) and write model/data/<set>.json.')
    ap.add_argument('--parameters', choices=PARAMETER_SETS, default='paper',
                    help='parameter set to fit: paper (the paper\'s stated values fixed, '
                         'fitted to the fit-group claims R1-R7) or reconstructed (all fifteen '
                         'values to R1-R14); default paper')
    ap.add_argument('--maxfev', type=int, default=3000,
                    help='evaluations in all rounds together (one is ~0.03 s); default 3000')
    ap.add_argument('--seed', type=int, default=0, help='seed of the restarts; default 0')
    ap.add_argument('--restarts', type=int, default=2,
                    help='restarts from perturbations of the best point; default 2')
    ap.add_argument('--from-start', action='store_true',
                    help='start from the starting values in parameters.py, not the set\'s file')
    ap.add_argument('--out', help='output file (default: the set\'s file in model/data/)')
    sweep.add_scheduler_argument(ap)
    a = ap.parse_args(argv)
    out = a.out or str(SET_FILES[a.parameters])
    src = SET_FILES[a.parameters]
    previous = (json.loads(src.read_text()).get('runs', [])
                if src.exists() and not a.from_start else [])
    t0 = time.time()
    try:
        p, c, nfev, failures = fit(a.parameters, a.maxfev, a.seed, a.restarts,
                                   from_start=a.from_start, scheduler=a.scheduler,
                                   workers=a.workers)
    except sweep.SweepError as error:
        print(f'reconstruct: {error}', file=sys.stderr)
        return 2
    wall = time.time() - t0
    values = {n: float(p[INDEX[n]]) for n in fitted_names(a.parameters)}
    run = {'seed': a.seed, 'maxfev': a.maxfev, 'restarts': a.restarts,
           'from_start': a.from_start, 'evaluations': nfev, 'wall_s': round(wall, 1),
           'cost': c, 'objective': list(OBJECTIVE_IDS[a.parameters]),
           'failed_evaluations': failures.to_json()}
    doc = {'parameter_set': a.parameters,
           'method': 'Nelder-Mead (adaptive) in logit-mapped bounds, claims '
                     f'{", ".join(OBJECTIVE_IDS[a.parameters])} scaled by their tolerances',
           'seed': a.seed, 'maxfev': a.maxfev, 'restarts': a.restarts, 'cost': c,
           'date': datetime.date.today().isoformat(), 'runs': previous + [run],
           'at_bounds': at_bounds(values, set_name=a.parameters), 'values': values}
    with open(out, 'w') as fh:
        json.dump(doc, fh, indent=2)
        fh.write('\n')
    reg = parameter_set(a.parameters)
    for n, v in values.items():
        print(f'{n:32s} {v:.6g} {reg[n].unit}')
    print(f'cost {c:.3f}, {nfev} evaluations ({failures.text()}), {wall:.0f} s; at a bound: '
          f'{", ".join(doc["at_bounds"]) or "none"}; written to {out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
