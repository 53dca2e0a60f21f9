"""
Sensitivity analysis as in the paper: +1 % on each parameter, % change of Foutput.

Foutput's change is measured on its mean over the movement (release to the unperturbed
impact), i.e. on the impulse that drives the lower bar, for 100 N / MO 33.5 / TD 3.7.  (An RMS
of the trace difference was tried first: it mostly measures the phase of the 300 Hz
tooth-suspension ringing, which puts mandible mass and suspension stiffness on top.)
"""

from __future__ import annotations

import numpy as np

from ..model import simulate_batch
from ..model.parameters import INDEX, NAMES, REGISTRY, defaults
from .claims import REF

# The paper's dominant group, its words -> our parameter names, one for one: "the parameters
# of the passive force-length curve of the muscle fibers in both muscles [passive_stiffness,
# passive_scale], the parameter determining the stiffness of the tendinous sheet of both
# muscles [tendon_shape, tendon_strain_at_fmax], the optimal length of the fibers and
# tendinous sheet of muscle 1 [closer_optimal_fibre_length, closer_tendon_rest_length], the
# fiber type composition of muscle 1 [closer_type2_fraction], the initial force exerted by the
# cocontracting jaw-opening muscles [opener_force], and the mass of the lower bar".
DOMINANT = ('passive_stiffness', 'passive_scale', 'tendon_shape', 'tendon_strain_at_fmax',
            'closer_optimal_fibre_length', 'closer_tendon_rest_length',
            'closer_type2_fraction', 'opener_force', 'lower_bar_mass')
# values that only define where the reference bite is, or are zero: a 1 % change is no test;
# the normalized fibre lengths at the reference bite (1.22, 0.71) are results of the paper's
# geometric transformation, not parameters of its model (see COUPLED)
SKIP = ('reference_bite_force', 'reference_mouth_opening', 'passive_slack_length',
        'closer_norm_fibre_length_ref', 'opener_norm_fibre_length_ref')
# The paper's muscle lengths come from the morphometry, so +1 % on an optimal fibre length
# leaves the fibres' length in metres at the reference bite as it was: the normalized length
# there falls by the same factor.
COUPLED = {'closer_optimal_fibre_length': 'closer_norm_fibre_length_ref',
           'opener_optimal_fibre_length': 'opener_norm_fibre_length_ref'}


def sensitivities(params=None) -> dict:
    """Parameter name -> % change of Foutput for a +1 % change of that parameter."""
    p = defaults() if params is None else np.asarray(params, dtype=np.float64)
    names = [n for n in NAMES if n not in SKIP and p[INDEX[n]] != 0.0]
    P = np.repeat(p[None, :], len(names) + 1, axis=0)
    for i, n in enumerate(names):
        P[i + 1, INDEX[n]] *= 1.01
        if n in COUPLED:
            P[i + 1, INDEX[COUPLED[n]]] /= 1.01
    trials = simulate_batch([REF] * (len(names) + 1), P, t_max_s=0.05, after_impact_s=0.0)
    base = trials[0]
    mask = (base.t >= 0) & (base.t <= base.impact_time_s)
    t = base.t[mask]
    mean0 = np.mean(base['f_output_n'][mask])
    out = {}
    for n, tr in zip(names, trials[1:]):
        mean1 = np.mean(np.interp(t, tr.t, tr['f_output_n']))
        out[n] = float(100.0 * abs(mean1 - mean0) / mean0)
    return out


def describe(sens: dict) -> list[tuple[str, float, str]]:
    """(name, % change, kind) sorted by size."""
    return sorted(((n, v, REGISTRY[n].kind) for n, v in sens.items()), key=lambda r: -r[1])
