"""The trial-parallel SIMD kernel (model.simd) against the scalar reference kernel."""

import math

import numba
import numpy as np
import pytest

from jaw_sim_pkg import model
from jaw_sim_pkg.mechanisms.base import fill_tables, table_times
from jaw_sim_pkg.model import simd, vecmath
from jaw_sim_pkg.model.simulate import KERNEL_ENV

AGREE = 1e-9    # the bound: SIMD and scalar kernels agree to this


def _ulps(got, want):
    return np.max(np.abs(got - want) / np.spacing(np.abs(want)))


@numba.njit(error_model='numpy')
def _apply(kind, x, b, out):
    for i in range(x.shape[0]):
        if kind == 0:
            out[i] = vecmath.exp(x[i])
        elif kind == 1:
            out[i] = vecmath.log(x[i])
        elif kind == 2:
            out[i] = vecmath.pow(x[i], b)
        else:
            out[i] = vecmath.sin(x[i])


def _vm(kind, x, b=0.0):
    out = np.empty_like(x)
    _apply(kind, np.asarray(x, dtype=np.float64), b, out)
    return out


def test_vecmath_within_two_ulp_of_libm():
    rng = np.random.default_rng(0)
    x = rng.uniform(-700.0, 700.0, 20000)
    assert _ulps(_vm(0, x), np.exp(x)) <= 2.0
    pos = np.exp(rng.uniform(-700.0, 700.0, 20000))
    assert _ulps(_vm(1, pos), np.log(pos)) <= 2.0
    near1 = rng.uniform(0.3, 3.0, 20000)        # normalized lengths: l^0.545, |.|^2.46
    for b in (0.545, 2.46, 1.5):
        # pow = exp(b log x): the error of b log x grows with its size (vecmath's bound)
        want = near1 ** b
        ulps = np.abs(_vm(2, near1, b) - want) / np.spacing(want)
        assert np.all(ulps <= 2.0 + 2.0 * np.abs(b * np.log(near1)) + 1.0)
    s = rng.uniform(-1e5, 1e5, 20000)
    assert np.max(np.abs(_vm(3, s) - np.sin(s))) <= 2.3e-16


def test_vecmath_special_values():
    special = np.array([0.0, np.inf, -np.inf, np.nan, -1.0, -800.0, 800.0])
    with np.errstate(over='ignore', invalid='ignore', divide='ignore'):
        np.testing.assert_array_equal(_vm(0, special), np.exp(special))
        np.testing.assert_array_equal(_vm(1, special), np.log(special))
    zero, eight = _vm(2, np.array([0.0, 4.0]), 1.5)
    assert zero == 0.0 and abs(eight - 8.0) <= 2 * np.spacing(8.0)
    assert math.isnan(_vm(2, np.array([-1.0]), 1.5)[0])


def _assert_agree(conditions, params=None, aux_hooks=None, **kw):
    """SIMD and scalar trials: same rows, and every channel within AGREE of its own scale."""
    ref = model.simulate_batch(conditions, params, aux_hooks=aux_hooks, kernel='scalar', **kw)
    vec = simd.simulate_batch_simd(conditions, params, aux_hooks=aux_hooks, **kw)
    worst = 0.0
    for a, b in zip(ref, vec):
        assert a.data.shape == b.data.shape, a.condition.label
        assert a.converged and b.converged
        scale = np.maximum(np.nanmax(np.abs(a.data), axis=0), 1e-12)
        both = np.isnan(a.data) & np.isnan(b.data)
        diff = np.where(both, 0.0, np.abs(a.data - b.data)) / scale
        worst = max(worst, float(np.max(diff)))
        assert abs(b.impact_time_s - a.impact_time_s) <= AGREE * a.impact_time_s
        assert abs(b.impact_velocity_m_s / a.impact_velocity_m_s - 1.0) <= AGREE
        assert b.recruitment == a.recruitment
    assert worst <= AGREE, worst
    return ref


# the first run compiles the SIMD kernel (about 30-100 s on a shared 2-core machine)
@pytest.mark.timeout(600)
def test_simd_agrees_with_scalar_on_the_48_conditions():
    ref = _assert_agree(model.experiment_grid(), after_impact_s=0.005)
    # the comparison is of unloadings, not of rows at rest
    assert all(t.impact_velocity_m_s > 0.05 for t in ref)


@pytest.mark.timeout(600)
def test_simd_agrees_with_mechanisms_tables_and_ablations():
    """The general variant: every mechanism switch on in some lane, time tables, ablations."""
    conds = [model.Condition(60.0, 0.0335, 0.0037), model.Condition(140.0, 0.0255, 0.0055),
             model.Condition(100.0, 0.0335, 0.006, free_jaw=True),
             model.Condition(100.0, 0.0335, 0.006, free_jaw=True,
                             ablation='rigid_closer_tendon'),
             model.Condition(100.0, 0.0335, 0.006, free_jaw=True,
                             ablation='no_force_velocity'),
             model.Condition(100.0, 0.0335, 0.0037)]
    p = model.defaults()
    P = np.tile(p, (len(conds), 1))
    switches = {'reflex_depth': 0.5, 'deactivation_depth': 0.3, 'sarcomere_length_spread': 0.1,
                'force_depression': 1.0, 'short_range_stiffness': 0.5,
                'hyoid_follow_fraction': 0.3}
    for i, (name, value) in enumerate(switches.items()):
        P[i, model.parameters.INDEX[name]] = value
    P[0, model.parameters.INDEX['force_enhancement']] = 2.0
    P[1, model.parameters.INDEX['tooth_suspension_damping']] = 200.0
    t = table_times()

    def tables(aux):
        fill_tables(aux, {'force_n': 5.0 * np.minimum(t / 0.01, 1.0),
                          'closer_gain': 1.0 - 0.2 * np.minimum(t / 0.02, 1.0)})
    hooks = [None, None, None, None, None, tables]
    _assert_agree(conds, P, aux_hooks=hooks, t_max_s=0.08)


def test_kernel_switch(monkeypatch):
    conds = [model.Condition(), model.Condition(60.0)]
    monkeypatch.setenv(KERNEL_ENV, 'simd')
    by_env = model.simulate_batch(conds)
    direct = simd.simulate_batch_simd(conds)
    for a, b in zip(by_env, direct):
        np.testing.assert_array_equal(a.data, b.data)
    monkeypatch.setenv(KERNEL_ENV, 'gpu')
    with pytest.raises(ValueError, match="JAW_SIM_KERNEL='gpu' is not a kernel"):
        model.simulate_batch(conds)
    with pytest.raises(ValueError, match="kernel='fast'"):
        model.simulate_batch(conds, kernel='fast')


def _same(a, b):
    """Two runs of one trial: bitwise the same rows and summary."""
    np.testing.assert_array_equal(a.data, b.data, err_msg=a.condition.label)
    assert (a.impact_time_s, a.impact_velocity_m_s, a.converged) == \
        (b.impact_time_s, b.impact_velocity_m_s, b.converged)


@pytest.mark.timeout(600)
def test_a_simd_trial_does_not_depend_on_its_batch():
    """
    A trial's result is bitwise the same alone, in any order, beside any trials, on 1 or 2 threads.

    The batch mixes the fast variant, the general one (a mechanism switch) and a law the
    SIMD kernel lacks (the reference kernel's trial); the finder's shared runs rely on this
    (``diagnosis.predict``), as the scalar kernel gives it.
    """
    grid = model.experiment_grid()[::3]
    grid = grid + grid[:4]
    p = model.defaults()
    P = np.tile(p, (len(grid), 1))
    P[-4:-1, model.parameters.INDEX['reflex_depth']] = 0.4            # the general variant
    P[-1, model.parameters.INDEX['tendon_linear_fraction']] = 0.2     # the reference kernel's
    kw = dict(t_max_s=0.06, after_impact_s=0.005)
    threads = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        full = simd.simulate_batch_simd(grid, P, **kw)
        numba.set_num_threads(max(2, threads))
        for a, b in zip(full, simd.simulate_batch_simd(grid[::-1], P[::-1], **kw)[::-1]):
            _same(a, b)
    finally:
        numba.set_num_threads(threads)
    for i in (0, 1, len(grid) - 5, len(grid) - 2, len(grid) - 1):
        _same(full[i], simd.simulate_batch_simd([grid[i]], P[i], **kw)[0])
    # changing one trial moves no other
    Q = P.copy()
    Q[3, model.parameters.INDEX['closer_fmax']] *= 1.01
    moved = simd.simulate_batch_simd(grid, Q, **kw)
    assert not np.array_equal(moved[3].data, full[3].data)
    for i in set(range(len(grid))) - {3}:
        _same(full[i], moved[i])
