"""
The benchmark's pure-Python rhs (bench/python_rhs.py) stays equal to the numba model rhs.

The benchmark times scipy's solve_ivp on a second, plain-Python implementation of the model;
these tests keep that transcription from drifting away from ``model.dynamics.rhs``.  No
timings here, and no OpenSim.
"""

import importlib.util
import pathlib
import sys

import numpy as np
import pytest

from jaw_sim_pkg.model import (Condition, defaults, dynamics, layout as L, make, simulate,
                               static_state)

BENCH = pathlib.Path(__file__).resolve().parents[1] / 'bench'


def _load(name):
    """Import bench/<name>.py (bench/ is a folder of scripts, not a package)."""
    spec = importlib.util.spec_from_file_location(f'bench_{name}', BENCH / f'{name}.py')
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module     # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


python_rhs = _load('python_rhs')


def test_python_rhs_equals_model_rhs_at_random_states():
    assert python_rhs.max_relative_difference(n_states=200, seed=1) <= 1e-9


def test_python_rhs_equals_model_rhs_with_other_parameters():
    p = make(passive_stiffness=9.0, tendon_shape=3.0, opener_force=8.0,
             closer_tendon_rest_length=0.12, device_offset_force=1.0)
    assert python_rhs.max_relative_difference(n_states=100, seed=2, params=p) <= 1e-9


def test_python_rhs_counts_its_calls_and_matches_at_the_static_bite():
    p = defaults()
    y0, aux = static_state(p, Condition())
    f = python_rhs.PythonRhs(p, aux)
    expected = np.empty(L.N_STATE)
    dynamics.rhs(0.0, y0, p, aux, expected)
    np.testing.assert_allclose(f(0.0, y0), expected, rtol=1e-9, atol=1e-9)
    assert f.calls == 1


@pytest.mark.parametrize('kwargs', [{'reflex_depth': 0.3}, {'hyoid_follow_fraction': 0.2}])
def test_python_rhs_refuses_what_it_does_not_cover(kwargs):
    p = make(**kwargs)
    y0, aux = static_state(p, Condition())
    with pytest.raises(ValueError, match='paper'):
        python_rhs.PythonRhs(p, aux)


def test_python_rhs_refuses_ablations():
    p = defaults()
    y0, aux = static_state(p, Condition(ablation='no_force_velocity'))
    with pytest.raises(ValueError, match='ablation'):
        python_rhs.PythonRhs(p, aux)


def test_the_kernel_profile_counts_the_compiled_kernels_integration():
    """
    bench/kernel_profile.py's counts come from the kernel's own integration, in Python.

    Its Newton iterations are counted where they run (``integrator._solve_collocation``, a
    compiled function of its own, swapped for its Python body): two stage right-hand sides
    and one LU solve per iteration.  Before that swap the counting run stopped at a typing
    error.
    """
    profile = _load('kernel_profile')
    cond = Condition(100.0, 0.0335, 0.0037)
    c = profile.count([cond], defaults())
    assert c.steps > 0 and c.jacobians > 0 and c.rows > 0
    assert c.newton >= c.steps            # at least one iteration a step
    assert c.rhs_stage == 2 * c.newton
    assert c.rhs_jacobian <= c.jacobians * (L.N_STATE + 1)


def test_the_flop_count_runs_the_compiled_kernels_integration():
    """
    bench/flops.py's counting run is the kernel's own integration, in Python, counted.

    Its impact velocity is the compiled kernel's, and its counts add up: two right-hand sides
    per Newton iteration, N_STATE + 1 per Jacobian at most, one recorded row per output row.
    """
    flops = _load('flops')
    cond = Condition(100.0, 0.0335, 0.0037)
    counts = flops.count_evaluations([cond], t_max_s=0.04)
    compiled = simulate(cond, t_max_s=0.04, after_impact_s=0.0)
    assert counts.impact_velocities_m_s[0] == pytest.approx(compiled.impact_velocity_m_s,
                                                             rel=1e-12)
    assert counts.radau_steps > 0 and counts.jacobians > 0
    newton_rhs = 2 * counts.newton_iterations
    assert newton_rhs < counts.rhs_released + counts.rhs_held
    assert counts.rhs_released + counts.rhs_held <= \
        newton_rhs + counts.jacobians * (L.N_STATE + 1)
