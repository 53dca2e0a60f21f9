"""
A measurement, not a plug-in: why a random hold tremor needs release offsets (issue 12).

The set of the table in examples/README.md (small protocol, seed 5, ``physiological_tremor.py``
at 2.5 N or as given) is synthesized twice: with noise (for the noise floors), and without
noise or subject spread but with the same hold phases (for the means).  The noise-free means
are compared, in the noisy set's noise floors, with the finder's prediction at the true
values, released

* from the data's held line (the release offsets at zero), and
* from the muscles' bite, the nominal force (what the finder cannot know).

It prints each condition's mean hold phase, its held line and both misfits.

``--uniform N`` first compares the mean over N evenly spaced hold phases with the part locked
to the release alone (no hold tremor), both from the nominal bite.  This measures how far
the expectation over phases is from the response at zero hold tremor (the nonlinearity).

``--diagnose`` then runs the diagnosis with the file alone.  The tremor acts in the hold, so
the refit frees a release offset per condition with the prior the tremor's draws imply
(``refit.release_free``; examples/README.md, "A hook acting in the hold").

    python examples/measure_tremor_held_line.py [--force 2.5] [--uniform 16] [--diagnose]
                                               [--seed 5]
"""

import argparse
import dataclasses
import math
import pathlib

import numpy as np

from jaw_sim_pkg.diagnosis import explain, predict as P, refit
from jaw_sim_pkg.diagnosis.dataset import group
from jaw_sim_pkg.diagnosis.synth import Protocol, synthesize
from jaw_sim_pkg.mechanisms import load_plugin
from jaw_sim_pkg.mechanisms.hooks import trial_rng
from jaw_sim_pkg.model.parameters import defaults

FILE = pathlib.Path(__file__).with_name('physiological_tremor.py')
SMALL = Protocol(fstarts_n=(40.0, 100.0), mouth_openings_m=(0.0245, 0.0335),
                 travels_m=(0.0037,), subjects=2, repeats=2)
SEED = 5


def subject(trials):
    return [cd for cd in group(trials) if cd.fixture is None]


def hold_phases(protocol, seed):
    """The hold phase synthesis drew for each trial, by condition label."""
    conds, out = protocol.conditions(), {}
    for i in range(protocol.subjects * len(conds) * protocol.repeats):
        c = conds[(i // protocol.repeats) % len(conds)]
        out.setdefault(c.label, []).append(trial_rng(seed, i, 0, 0).uniform(0.0, 2 * math.pi))
    return out


def misfits(mech, vals):
    """Print each condition's misfit at the truth, from the held line and from the bite."""
    noisy = subject(synthesize(mech.name, SEED, 0.8, SMALL, mech, settings=vals)[0])
    # the means: the same hold phases, no noise, and both subjects the registry's (the truth)
    exact = dataclasses.replace(SMALL, noise=False, subject_spread=False)
    clean = subject(synthesize(mech.name, SEED, 0.8, exact, mech, settings=vals)[0])
    bite = [dataclasses.replace(cd, hold_line=(cd.condition.fstart_n, 0.0)) for cd in clean]
    from_held = P.predict(clean, defaults(), mech, vals)
    from_bite = P.predict(bite, defaults(), mech, vals)
    phases = hold_phases(SMALL, SEED)
    chi2 = {'held line': 0.0, 'muscles\' bite': 0.0}
    for a, b, p1, p2 in zip(noisy, clean, from_held, from_bite):
        m = refit.fit_mask(b)
        ph = np.array(phases[b.condition.label])
        print(f'{b.condition.label}: mean sin(hold phase) {np.sin(ph).mean():+.2f}, held line '
              f'{b.release_force_n:.2f} N, muscles {b.condition.fstart_n:g} N')
        for s in refit.FIT_SIGNALS:
            floor = np.interp(b.t_s, a.t_s, refit.noise_scale(a, s))[m]
            for name, pr in (('held line', p1), ('muscles\' bite', p2)):
                d = (b.mean(s) - pr.signal(s))[m] / floor
                chi2[name] += float(d @ d)
                i = int(np.argmax(np.abs(d)))
                print(f'   {s:10s} released from the {name:13s}: max {d[i]:+7.2f} floors at '
                      f'{b.t_s[m][i] * 1e3:4.1f} ms, of one sign in '
                      f'{max(np.mean(d > 0), np.mean(d < 0)) * 100:3.0f} % of the window')
    print('chi-square at the truth:', {k: round(v, 1) for k, v in chi2.items()})


def uniform_phases(mech, vals, n):
    """Print how far the mean over n even hold phases is from no hold tremor (same bite)."""
    cls = type(mech)

    class Even(cls):
        stochastic = False

        def hook_values(self, values, condition, trial=None, rng=None):
            q = cls.hook_values(self, values, condition)
            if trial is not None:
                q[2:] = values['tremor_force_n'], 2 * math.pi * (trial % n + 0.5) / n
            return q

    prot = dataclasses.replace(SMALL, subjects=1, repeats=n, noise=False, subject_spread=False,
                               calibration_repeats=0)
    even = subject(synthesize(mech.name, SEED, 0.8, prot, Even(), settings=vals)[0])
    mean_only = Even()
    mean_only.hook_values = lambda values, condition, trial=None, rng=None: cls.hook_values(
        mean_only, values, condition)
    locked = subject(synthesize(mech.name, SEED, 0.8, prot, mean_only, settings=vals)[0])
    for a, b in zip(even, locked):
        m = a.t_s >= 0.0
        d = (a.mean('position_m') - np.interp(a.t_s, b.t_s, b.mean('position_m')))[m]
        print(f'{a.condition.label}: mean over {n} even hold phases - no hold tremor: position '
              f'max {np.max(np.abs(d)) * 1e6:.2f} um; held line {a.release_force_n:.3f} N')


def diagnose_with_file(mech, vals):
    """Diagnose the set with the file alone: the refit's release offsets (refit.release_free)."""
    trials, _ = synthesize(mech.name, SEED, 0.8, SMALL, mech, settings=vals)
    d = explain.diagnose(group(trials), [mech])
    best = d.candidates[0]
    a = best.fit.values['tremor_force_n']
    key = P.RELEASE_PREFIX
    offsets = ', '.join(f'{k[len(key):]} {v:+.2f} N' for k, v in best.fit.values.items()
                        if k.startswith(key))
    print(f'diagnosed with the file: {d.verdict}, {best.mechanism.name} dBIC '
          f'{best.delta_bic:.1f}, tremor_force_n {a:.3f} +- '
          f'{best.fit.uncertainty["tremor_force_n"]:.3f} N (hidden {vals["tremor_force_n"]:g}); '
          f'release offsets {offsets}')


def main():
    global SEED
    ap = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    ap.add_argument('--force', type=float, default=2.5, help='tremor amplitude [N]')
    ap.add_argument('--uniform', type=int, default=0, help='even hold phases to average')
    ap.add_argument('--diagnose', action='store_true', help='diagnose with the file')
    ap.add_argument('--seed', type=int, default=SEED, help='the set\'s seed')
    args = ap.parse_args()
    SEED = args.seed
    mech = load_plugin(FILE)
    vals = {'tremor_force_n': args.force}
    if args.uniform:
        uniform_phases(mech, vals, args.uniform)
    misfits(mech, vals)
    if args.diagnose:
        diagnose_with_file(mech, vals)


if __name__ == '__main__':
    main()
