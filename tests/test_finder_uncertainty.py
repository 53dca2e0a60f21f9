"""
The finder's reported intervals (diagnosis/uncertainty.py): a cluster bootstrap over subjects.

A linear problem whose answer is known: one parameter, the mean force offset of the
recordings.  Its least-squares estimate is the grand mean; when subjects differ, the honest
standard error is the spread of the subject means / sqrt(S), several times what the Jacobian's
sample-independent 1-sigma says.  The reported sd is that standard error times the 68.3 %
Student-t factor of S - 1 degrees of freedom, so that +- 1 sd covers the truth in 68 % of
sets even with two subjects.
"""

from __future__ import annotations

import numpy as np

from jaw_sim_pkg.diagnosis import refit, uncertainty
from jaw_sim_pkg.diagnosis.dataset import ConditionData, velocity
from jaw_sim_pkg.model.conditions import Condition

DT_S = 1e-4
N_SAMPLES = 400
SUBJECT_SD_N = 2.0       # between-subject spread of the offset
TRIAL_SD_N = 0.3         # white noise per sample


def _data(rng, subjects=6, repeats=3, conditions=3, subject_sd=SUBJECT_SD_N, labels=True):
    t = np.arange(N_SAMPLES) * DT_S
    offsets = rng.normal(0.0, subject_sd, subjects)
    out = []
    for c in range(conditions):
        f, subj = [], []
        for s in range(subjects):
            for _ in range(repeats):
                f.append(10.0 + offsets[s] + rng.normal(0.0, TRIAL_SD_N, t.size))
                subj.append(f's{s}')
        f = np.array(f)
        x = np.zeros_like(f)
        out.append(ConditionData(Condition(40.0 + 20 * c), t, f, x, velocity(x, DT_S), 0.02,
                                 subjects=tuple(subj) if labels else ()))
    return out, offsets


def _offset_fit(data, lo=0.0, hi=20.0):
    """The least-squares fit of a constant force (its Jacobian in [0, 1] coordinates)."""
    par = refit.FreeParameter('force_offset', 'subject', lo, hi)
    rows, jac = [], []
    mean = np.mean([cd.mean('force_n')[refit.fit_mask(cd)].mean() for cd in data])
    for cd in data:
        m = refit.fit_mask(cd)
        for s in refit.FIT_SIGNALS:
            scale = refit.noise_scale(cd, s)[m]
            model = mean if s == 'force_n' else 0.0
            rows.append((cd.mean(s)[m] - model) / scale)
            jac.append((-(hi - lo) / scale) if s == 'force_n' else np.zeros(m.sum()))
    r = np.concatenate(rows)
    j = np.concatenate(jac)[:, None]
    u = np.array([(mean - lo) / (hi - lo)])
    sd_jac = refit.uncertainty((par,), u, j, float(r @ r), r.size)['force_offset']
    f = refit.FitResult(np.zeros(1), [], {}, float(r @ r), 0.0, r.size, 1, [], 1,
                        {'force_offset': sd_jac}, (par,), u, j, None, 0, np.zeros(0))
    return f, mean


def test_bootstrap_gives_the_standard_error_of_the_subject_means():
    rng = np.random.default_rng(3)
    ratios, jac_ratios = [], []
    for _ in range(6):
        data, offsets = _data(rng)
        f, _ = _offset_fit(data)
        sd_b = uncertainty.bootstrap_sd(data, f, n_boot=600, seed=1)['force_offset']
        # the subject means' standard error (trial noise is in them, and small)
        subj_means = [np.mean([cd.force_n[i].mean() for cd in data
                               for i in range(cd.n) if cd.subjects[i] == f's{s}'])
                      for s in range(len(offsets))]
        se = np.std(subj_means, ddof=1) / np.sqrt(len(subj_means))
        ratios.append(sd_b / (se * uncertainty.t_factor(len(subj_means) - 1)))
        jac_ratios.append(f.uncertainty['force_offset'] / se)
    assert 0.8 < np.median(ratios) < 1.25, ratios
    # the sample-independent curvature is blind to the subjects: far too narrow
    assert np.median(jac_ratios) < 0.3, jac_ratios


def test_without_subject_labels_trials_are_resampled_per_condition():
    rng = np.random.default_rng(4)
    data, _ = _data(rng, subjects=1, repeats=8, subject_sd=0.0, labels=False)
    f, _ = _offset_fit(data)
    sd_b = uncertainty.bootstrap_sd(data, f, n_boot=600, seed=2)['force_offset']
    # white noise: the SE of the grand mean over all samples of all trials
    n_trials = sum(cd.n for cd in data)
    n_samples = int(refit.fit_mask(data[0]).sum())
    se = TRIAL_SD_N / np.sqrt(n_trials * n_samples)
    assert 0.7 < sd_b / (se * uncertainty.t_factor(data[0].n - 1)) < 1.4, (sd_b, se)


def test_one_sd_covers_the_truth_in_68_percent_of_sets_with_two_subjects():
    """
    The truth is the population's mean (10 N); each set has two subjects, two repeats each.

    Without the Student-t factor the interval is a one-degree-of-freedom sd: it covers 50 %.
    """
    rng = np.random.default_rng(11)
    hits, hits_plain, n_sets = 0, 0, 400
    for k in range(n_sets):
        data, _ = _data(rng, subjects=2, repeats=2, conditions=2)
        f, mean = _offset_fit(data)
        sd = uncertainty.bootstrap_sd(data, f, n_boot=100, seed=k)['force_offset']
        err = abs(mean - 10.0)
        hits += err <= sd
        hits_plain += err <= sd / uncertainty.t_factor(1)
    assert 0.62 <= hits / n_sets <= 0.75, hits / n_sets
    assert hits_plain / n_sets < 0.57, hits_plain / n_sets


def test_a_fit_without_a_jacobian_has_no_bootstrap():
    rng = np.random.default_rng(5)
    data, _ = _data(rng)
    f, _ = _offset_fit(data)
    f.jac = None
    assert uncertainty.bootstrap_sd(data, f) == {}
    assert uncertainty.with_bootstrap(data, f) is f


def test_the_curvature_is_the_floor_when_the_subjects_happen_to_agree():
    """Two subjects with the same offset: the bootstrap sees no spread, the noise is still there."""
    rng = np.random.default_rng(6)
    data, _ = _data(rng, subjects=2, repeats=2, conditions=2, subject_sd=0.0)
    f, _ = _offset_fit(data)
    boot = uncertainty.bootstrap_sd(data, f, n_boot=200)['force_offset']
    reported = uncertainty.with_bootstrap(data, f, n_boot=200).uncertainty['force_offset']
    assert reported == max(boot, f.uncertainty['force_offset'])
    assert reported >= f.uncertainty['force_offset'] > 0
