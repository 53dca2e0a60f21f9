"""
Synthesis of recording sets like a real experiment, with one concealed mechanism (or none).

A set is a protocol of conditions (Fstart x mouth opening x travel), several virtual
subjects whose tuned parameters vary physiologically, repeats with trial-to-trial variation
of the cocontraction, and sensor noise.  The hidden mechanism is switched on for every
subject at one magnitude (a fraction of its physiological range).  The answer key is
returned separately and written *beside* the folder, never in it.
"""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np

from ..mechanisms import LIBRARY, Mechanism
from ..model import Condition, simulate_batch
from ..model.parameters import INDEX, REGISTRY, defaults
from .dataset import TrialRecord
from .predict import mechanism_hooks, sensor_view

DEFAULT_FSTARTS_N = (40.0, 70.0, 100.0)
DEFAULT_MOUTH_OPENINGS_M = (0.0245, 0.0335)
DEFAULT_TRAVELS_M = (0.0011, 0.0037)

# physiological between-subject variation (relative SD) of the tuned parameters
SUBJECT_SPREAD = {'passive_scale': 0.03, 'tendon_shape': 0.02, 'closer_type2_fraction': 0.03,
                  'opener_type2_fraction': 0.02, 'opener_force': 0.03}
OPENER_FORCE_TRIAL_SD_N = 0.15     # trial-to-trial variation of cocontraction
SYNTH_N_SUB = 2                     # internal Radau steps per output step of the recordings
FORCE_NOISE_N = 0.3                 # strain-gauge noise, SD
POSITION_NOISE_M = 2e-6             # position-sensor noise, SD
POSITION_RESOLUTION_M = 1e-6


@dataclasses.dataclass
class Protocol:
    fstarts_n: tuple = DEFAULT_FSTARTS_N
    mouth_openings_m: tuple = DEFAULT_MOUTH_OPENINGS_M
    travels_m: tuple = DEFAULT_TRAVELS_M
    subjects: int = 3
    repeats: int = 3
    sample_rate_hz: float = 10_000.0

    def conditions(self) -> list[Condition]:
        return [Condition(f, mo, td) for f, mo, td in
                itertools.product(self.fstarts_n, self.mouth_openings_m, self.travels_m)]


def resolve(name: str | None, plugin: Mechanism | None = None) -> Mechanism | None:
    if name in (None, 'none'):
        return None
    if plugin is not None and name == plugin.name:
        return plugin
    if name not in LIBRARY:
        known = ', '.join(list(LIBRARY) + ([plugin.name] if plugin else []))
        raise ValueError(f'mechanism {name!r} is unknown; known: {known} or none')
    return LIBRARY[name]


def synthesize(mechanism: str | None, seed: int, magnitude: float | None = None,
               protocol: Protocol | None = None, plugin: Mechanism | None = None):
    """Return (trials, answer) for a concealed set."""
    protocol = protocol or Protocol()
    rng = np.random.default_rng(seed)
    mech = resolve(mechanism, plugin)
    if magnitude is None:
        magnitude = float(rng.uniform(0.0, 1.0))
    if not 0.0 <= magnitude <= 1.0:
        raise ValueError(f'magnitude = {magnitude:g} is outside the allowed range 0-1 (a '
                         'fraction of the mechanism\'s physiological range)')
    values = mech.values_at_magnitude(magnitude) if mech else {}
    base = defaults()
    conds, params, meta = [], [], []
    for s in range(protocol.subjects):
        subj = base.copy()
        for name, sd in SUBJECT_SPREAD.items():
            p = REGISTRY[name]
            subj[INDEX[name]] = float(np.clip(subj[INDEX[name]] * (1 + sd * rng.standard_normal()),
                                              p.lower, p.upper))
        if mech:
            subj = mech.apply(subj, values)
        for c in protocol.conditions():
            for r in range(protocol.repeats):
                trial_p = subj.copy()
                trial_p[INDEX['opener_force']] += OPENER_FORCE_TRIAL_SD_N * rng.standard_normal()
                conds.append(c)
                params.append(trial_p)
                meta.append((f'S{s + 1}', r + 1))
    dt = 1.0 / protocol.sample_rate_hz
    t_max = 0.05
    # the recordings are integrated twice as finely as the finder's model (predict.N_SUB), so
    # the finder never profits from sharing the data's discretization
    sims = simulate_batch(conds, np.array(params), static_s=0.01, t_max_s=t_max,
                          after_impact_s=0.01, dt_s=dt, n_sub=SYNTH_N_SUB,
                          aux_hooks=mechanism_hooks(mech, values, conds))
    trials = []
    for c, p, (subj, rep), tr in zip(conds, params, meta, sims):
        f, x = sensor_view(tr.t, tr['f_output_n'], tr['lower_bar_position_m'], p, dt)
        f = f + FORCE_NOISE_N * rng.standard_normal(f.size)
        x = x + POSITION_NOISE_M * rng.standard_normal(x.size)
        x = np.round(x / POSITION_RESOLUTION_M) * POSITION_RESOLUTION_M
        trials.append(TrialRecord(c, tr.t.copy(), f, x, subj, rep))
    order = rng.permutation(len(trials))      # recording order says nothing either
    trials = [trials[i] for i in order]
    answer = {'mechanism': mech.name if mech else None, 'magnitude': magnitude,
              'hidden_parameters': {k: float(v) for k, v in values.items()}, 'seed': seed,
              'protocol': dataclasses.asdict(protocol)}
    return trials, answer
