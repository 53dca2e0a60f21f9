"""
Reference solution with scipy.integrate.solve_ivp (adaptive Radau/LSODA), same right-hand side.

Used by the tests to check the fixed-step integrator and by the benchmark as the baseline a
user would write first.  It calls the very same ``dynamics.rhs``; only the time stepping differs.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from . import layout as L
from .conditions import Condition
from .dynamics import evaluate, rhs
from .equilibrium import static_state
from .parameters import defaults


def simulate_reference(cond: Condition, params=None, *, method='Radau', rtol=1e-8, atol=None,
                       t_max_s=0.2, t_eval=None):
    """Integrate from the release to the impact; return (t_impact, v_impact, sol, aux)."""
    p = defaults() if params is None else np.asarray(params, dtype=np.float64)
    y0, aux = static_state(p, cond)
    aux[L.RELEASED] = 1.0
    free_jaw = (int(aux[L.FLAGS]) & L.FREE_JAW) != 0
    i_pos = L.MANDIBLE_POSITION if free_jaw else L.LOWER_BAR_POSITION
    i_vel = L.MANDIBLE_VELOCITY if free_jaw else L.LOWER_BAR_VELOCITY
    if atol is None:
        atol = np.array([1e-12, 1e-10] * 4)

    def f(t, y):
        dy = np.empty(L.N_STATE)
        rhs(t, y, p, aux, dy)
        return dy

    def impact(t, y):
        return y[i_pos] - cond.travel_m
    impact.terminal = True
    impact.direction = 1

    sol = solve_ivp(f, (0.0, t_max_s), y0, method=method, rtol=rtol, atol=atol,
                    events=impact, dense_output=True, t_eval=t_eval)
    if sol.t_events[0].size:
        t_imp = float(sol.t_events[0][0])
        v_imp = float(sol.y_events[0][0][i_vel])
    else:
        t_imp = v_imp = float('nan')
    return t_imp, v_imp, sol, aux


def channels_at(sol, aux, params, times) -> np.ndarray:
    """Return the recorded channels of a reference solution at ``times`` (rows x CHANNELS)."""
    p = defaults() if params is None else np.asarray(params, dtype=np.float64)
    out = np.empty((len(times), L.N_CHANNELS))
    dy = np.empty(L.N_STATE)
    for i, t in enumerate(times):
        evaluate(float(t), sol.sol(t), p, aux, dy, out[i])
    return out
