"""
Synthesis of recording sets like a real experiment, with one concealed mechanism (or none).

A set is a protocol of conditions (Fstart x mouth opening x travel), several virtual
subjects whose tuned parameters vary physiologically, repeats with trial-to-trial variation
of the cocontraction, and sensor noise.  The hidden mechanisms (none, one or several) are
switched on for every subject, each at one magnitude (a fraction of its physiological range);
the truth model may also differ structurally (``variants``).  The answer key, which lists
everything hidden, is returned separately and written *beside* the folder, never in it.
"""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np

from ..mechanisms import LIBRARY, Mechanism
from ..model import Condition, simulate_batch
from ..model.calibration_trial import DEFAULT_FIXTURES, simulate_calibration
from ..model.parameters import INDEX, REGISTRY, defaults
from ..recording.trials import TrialRecord
from . import variants as variant_mod
from ..mechanisms.hooks import (apply_sensors, batch_state_hook, check_hooked_trials,
                                in_calibration)
from .predict import SYNTH_HOLD_S, apply_all, mechanism_hooks, sensor_view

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
    ramp_n_s: float = 0.0      # the subject's force ramp before the release (0: a steady hold)
    noise: bool = True         # sensor noise and quantization (False: the exact signals)
    subject_spread: bool = True   # subjects and repeats differ (False: all are the registry's)
    calibration_repeats: int = 3  # calibration trials per fixture (model.calibration_trial)

    def conditions(self) -> list[Condition]:
        return [Condition(f, mo, td) for f, mo, td in
                itertools.product(self.fstarts_n, self.mouth_openings_m, self.travels_m)]


def vary_subject(base: np.ndarray, rng) -> np.ndarray:
    """Return ``base`` with the tuned values varied between subjects (``SUBJECT_SPREAD``)."""
    subj = base.copy()
    for name, sd in SUBJECT_SPREAD.items():
        p = REGISTRY[name]
        subj[INDEX[name]] = float(np.clip(subj[INDEX[name]] * (1 + sd * rng.standard_normal()),
                                          p.lower, p.upper))
    return subj


def resolve(name: str | None, plugin=None) -> Mechanism | None:
    """Return the mechanism called ``name``: a plug-in's (one or a list) or the library's."""
    if name in (None, 'none'):
        return None
    plugins = [] if plugin is None else ([plugin] if isinstance(plugin, Mechanism) else
                                         list(plugin))
    for pl in plugins:
        if name == pl.name:
            return pl
    if name not in LIBRARY:
        known = ', '.join(list(LIBRARY) + [pl.name for pl in plugins])
        raise ValueError(f'mechanism {name!r} is unknown; known: {known} or none')
    return LIBRARY[name]


def resolve_all(names, plugin=None) -> list[Mechanism]:
    """'a,b', ['a', 'b'], 'none' or None -> the mechanisms (no name twice)."""
    if names is None:
        return []
    if isinstance(names, str):
        names = [n.strip() for n in names.split(',') if n.strip()]
    mechs = [m for m in (resolve(n, plugin) for n in names) if m is not None]
    seen = set()
    for m in mechs:
        if m.name in seen:
            raise ValueError(f'mechanism {m.name!r} is named twice')
        seen.add(m.name)
    return mechs


def _magnitudes(mechs, magnitude, rng) -> list[float]:
    if magnitude is None:
        mags = [float(rng.uniform(0.0, 1.0)) for _ in mechs]
    elif isinstance(magnitude, (int, float)):
        mags = [float(magnitude)] * len(mechs)
    else:
        mags = [float(m) for m in magnitude]
        if len(mags) != len(mechs):
            raise ValueError(f'{len(mags)} magnitudes for {len(mechs)} mechanisms; give one '
                             'each (or one for all)')
    for m in mags:
        if not 0.0 <= m <= 1.0:
            raise ValueError(f'magnitude = {m:g} is outside the allowed range 0-1 (a '
                             'fraction of the mechanism\'s physiological range)')
    return mags


def _hidden_values(mechs, mags, settings) -> dict:
    values = {}
    for m, mag in zip(mechs, mags):
        values.update(m.values_at_magnitude(mag))
    for name, v in (settings or {}).items():
        par = next((q for m in mechs for q in m.parameters if q.name == name), None)
        if par is None:
            known = ', '.join(q.name for m in mechs for q in m.parameters) or 'none'
            raise ValueError(f'--set {name}: not a parameter of the hidden mechanisms '
                             f'(theirs: {known})')
        if not par.lower <= v <= par.upper:
            raise ValueError(f'--set {name} = {v:g} {par.unit} is outside its bounds '
                             f'[{par.lower:g}, {par.upper:g}]')
        values[name] = float(v)
    return values


def calibration_trials(base: np.ndarray, protocol: Protocol, rng, dt: float, mechs=(),
                       values: dict | None = None, seed=None, first_trial: int = 0) -> list:
    """
    Return the device's calibration session: each fixture released ``calibration_repeats`` times.

    The device and sensors are the truth model's (variants included).  No subject, so of the
    hidden mechanisms only the sensors' act (``hooks.in_calibration``), trial ``first_trial``
    on.  Noise as on the subject trials.
    """
    out = []
    sensing = [m for m in mechs if in_calibration(m)]
    for fx in DEFAULT_FIXTURES:
        for r in range(protocol.calibration_repeats):
            t, f_true, x_true = simulate_calibration(fx, base, dt_s=dt)
            f, x = sensor_view(t, f_true, x_true, base, dt)
            cond = Condition(fx.preload_n, REGISTRY['reference_mouth_opening'].value,
                             fx.travel_m)
            f, x = apply_sensors(sensing, values or {}, cond, t, f, x,
                                 trial=first_trial + len(out), seed=seed)
            if protocol.noise:
                f = f + FORCE_NOISE_N * rng.standard_normal(f.size)
                x = x + POSITION_NOISE_M * rng.standard_normal(x.size)
                x = np.round(x / POSITION_RESOLUTION_M) * POSITION_RESOLUTION_M
            out.append(TrialRecord(cond, t, f, x, 'calibration', r + 1, fixture=fx))
    return out


def synthesize(mechanism, seed: int, magnitude=None, protocol: Protocol | None = None,
               plugin=None, variants: dict | None = None, settings: dict | None = None):
    """
    Return (trials, answer) for a concealed set.

    ``mechanism``: a name, 'a,b' or a list (several effects at once), 'none' or None;
    ``magnitude``: one for all, one each, or None (random); ``variants``: {name: value} of
    ``diagnosis.variants`` (a structurally different truth model); ``settings``: {parameter:
    value} of the hidden mechanisms, over their magnitude's values.
    """
    protocol = protocol or Protocol()
    rng = np.random.default_rng(seed)
    mechs = resolve_all(mechanism, plugin)
    mags = _magnitudes(mechs, magnitude, rng)
    values = _hidden_values(mechs, mags, settings)
    variants = dict(variants or {})
    base = variant_mod.apply(defaults(), variants)
    conds, params, meta = [], [], []
    for s in range(protocol.subjects):
        subj = vary_subject(base, rng) if protocol.subject_spread else base.copy()
        subj = apply_all(subj, mechs, values)
        for c in protocol.conditions():
            for r in range(protocol.repeats):
                trial_p = subj.copy()
                if protocol.subject_spread:
                    trial_p[INDEX['opener_force']] += (OPENER_FORCE_TRIAL_SD_N
                                                       * rng.standard_normal())
                conds.append(c)
                params.append(trial_p)
                meta.append((f'S{s + 1}', r + 1))
    dt = 1.0 / protocol.sample_rate_hz
    t_max = 0.05
    # the recordings are integrated twice as finely as the finder's model
    # (predict.PREDICT_N_SUB), so the finder never profits from sharing the data's discretization
    # plug-in state hooks per trial: trial i is conds[i], with generators seeded from the seed
    hook, hook_q = batch_state_hook(mechs, values, conds, seed=seed)
    sims = simulate_batch(conds, np.array(params), static_s=SYNTH_HOLD_S, t_max_s=t_max,
                          after_impact_s=0.01, dt_s=dt, n_sub=SYNTH_N_SUB,
                          aux_hooks=mechanism_hooks(mechs, values, conds),
                          state_hook=hook, hook_q=hook_q)
    check_hooked_trials(mechs, sims, converged=True)
    trials = []
    for i, (c, p, (subj, rep), tr) in enumerate(zip(conds, params, meta, sims)):
        f_true = tr['f_output_n'].copy()
        if protocol.ramp_n_s > 0.0:
            # released while still building up the bite (as the rig's auto-trigger does)
            held = tr.t < 0.0
            f_true[held] = c.fstart_n + protocol.ramp_n_s * tr.t[held]
        f, x = sensor_view(tr.t, f_true, tr['lower_bar_position_m'], p, dt)
        f, x = apply_sensors(mechs, values, c, tr.t, f, x, trial=i, seed=seed)
        if protocol.noise:
            f = f + FORCE_NOISE_N * rng.standard_normal(f.size)
            x = x + POSITION_NOISE_M * rng.standard_normal(x.size)
            x = np.round(x / POSITION_RESOLUTION_M) * POSITION_RESOLUTION_M
        trials.append(TrialRecord(c, tr.t.copy(), f, x, subj, rep))
    # the sensors are the device's: a hidden calibration-kind effect acts on these trials too
    device = apply_all(base, [m for m in mechs if m.kind == 'calibration'], values)
    trials += calibration_trials(device, protocol, rng, dt, mechs, values, seed, len(trials))
    order = rng.permutation(len(trials))      # recording order says nothing either
    trials = [trials[i] for i in order]
    answer = {'mechanism': mechs[0].name if mechs else None,
              'magnitude': mags[0] if mechs else (0.0 if magnitude is None else magnitude),
              'mechanisms': [{'name': m.name, 'kind': m.kind, 'magnitude': mag,
                              'values': {q.name: float(values[q.name]) for q in m.parameters}}
                             for m, mag in zip(mechs, mags)],
              'hidden_parameters': {k: float(v) for k, v in values.items()},
              'variants': variants, 'seed': seed, 'protocol': dataclasses.asdict(protocol)}
    return trials, answer
