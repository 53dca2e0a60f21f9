"""
A measurement, not a plug-in: why the random hold tremor defeats the finder (issue 12).

The set of the table in examples/README.md (small protocol, seed 5, ``physiological_tremor.py``
at 2.5 N or as given) is synthesized twice: with noise (for the noise floors), and without
noise or subject spread but with the same hold phases (for the means).  The noise-free means
are compared, in the noisy set's noise floors, with the finder's prediction at the true
values, released

* from the data's held line (what the finder does), and
* from the muscles' bite, the nominal force (what the finder cannot know).

It prints each condition's mean hold phase, its held line and both misfits.

``--uniform N`` first compares the mean over N evenly spaced hold phases with the part locked
to the release alone (no hold tremor), both from the nominal bite.  This measures how far
the expectation over phases is from the response at zero hold tremor (the nonlinearity).

``--offsets`` then runs the diagnosis with the file alone and a prototype of a refit change
(see examples/README.md).  It frees one release-force offset per condition, with a Gaussian
prior of sd = the trials' held-force spread / sqrt(n), for a stochastic candidate only.  The
prototype patches ``refit.Problem`` and ``predict.release_conditions`` in this process only.

    python examples/measure_tremor_held_line.py [--force 2.5] [--uniform 16] [--offsets]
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
from jaw_sim_pkg.mechanisms.hooks import is_stochastic, trial_rng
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


def offsets_prototype(mech, vals):
    """Diagnose the set with the file alone, per-condition release offsets freed (prototype)."""
    key, stash = 'release_offset_n@', {}
    apply_all, release = P.apply_all, P.release_conditions

    def apply_all_(params, mechanisms, values):
        stash['values'] = values or {}
        return apply_all(params, mechanisms, values)

    def release_(data, params):
        v = stash.get('values', {})
        return [dataclasses.replace(c, fstart_n=c.fstart_n + v.get(key + cd.condition.label,
                                                                   0.0))
                for c, cd in zip(release(data, params), data)]

    init, start = refit.Problem.__init__, refit.Problem.start_unit

    def init_(self, data, mechanisms=(), *a, **kw):
        init(self, data, mechanisms, *a, **kw)
        drawn = [m for m in self.mechanisms if is_stochastic(m, m.defaults(), data[0].condition)]
        if not drawn:
            return
        extra = []
        for cd in data:
            if cd.fixture is None:
                held = cd.force_n[:, (cd.t_s >= -3e-3) & (cd.t_s <= -1e-3)].mean(axis=1)
                sd = max(held.std(ddof=1) / math.sqrt(held.size), 0.02)
                extra.append(refit.FreeParameter(key + cd.condition.label, drawn[0].name,
                                                 -6 * sd, 6 * sd, prior_sd=sd))
        self.free += tuple(extra)
        self.centre = np.concatenate([self.centre, np.zeros(len(extra))])

    def start_(self, values=None, magnitude=0.5):
        full = self.free
        self.free = tuple(f for f in full if not f.name.startswith(key))
        try:
            u = start(self, values, magnitude)
        finally:
            self.free = full
        return np.concatenate([u, np.full(len(full) - u.size, 0.5)])

    P.apply_all, P.release_conditions = apply_all_, release_
    refit.Problem.__init__, refit.Problem.start_unit = init_, start_
    trials, _ = synthesize(mech.name, SEED, 0.8, SMALL, mech, settings=vals)
    d = explain.diagnose(group(trials), [mech])
    best = d.candidates[0]
    a = best.fit.values['tremor_force_n']
    offsets = ', '.join(f'{k[len(key):]} {v:+.2f} N' for k, v in best.fit.values.items()
                        if k.startswith(key))
    print(f'with release offsets: {d.verdict}, {best.mechanism.name} dBIC {best.delta_bic:.1f}, '
          f'tremor_force_n {a:.3f} +- {best.fit.uncertainty["tremor_force_n"]:.3f} N (hidden '
          f'{vals["tremor_force_n"]:g}); offsets {offsets}')


def main():
    global SEED
    ap = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    ap.add_argument('--force', type=float, default=2.5, help='tremor amplitude [N]')
    ap.add_argument('--uniform', type=int, default=0, help='even hold phases to average')
    ap.add_argument('--offsets', action='store_true', help='diagnose with the prototype')
    ap.add_argument('--seed', type=int, default=SEED, help='the set\'s seed')
    args = ap.parse_args()
    SEED = args.seed
    mech = load_plugin(FILE)
    vals = {'tremor_force_n': args.force}
    if args.uniform:
        uniform_phases(mech, vals, args.uniform)
    misfits(mech, vals)
    if args.offsets:
        offsets_prototype(mech, vals)


if __name__ == '__main__':
    main()
