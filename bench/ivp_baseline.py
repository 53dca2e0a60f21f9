"""
Baseline (a): one unloading trial with scipy.integrate.solve_ivp (RK45) on the Python rhs.

The trial is the one ``model.simulate`` integrates: the static bite held for ``static_s``,
the release at t = 0, and the unloading until the lower bar (free jaw: the mandible) reaches
the travel distance, with the state reported every 0.1 ms (``t_eval``).  As a user would
write it: two ``solve_ivp`` calls (the rhs switches at the release), a terminal event at the
end stop, the impact velocity from the event's state.
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy.integrate import solve_ivp

from jaw_sim_pkg.model import layout as L
from jaw_sim_pkg.model.equilibrium import static_state

from python_rhs import PythonRhs

DT_S = 1e-4
RTOL = 1e-6
# absolute tolerances per state: positions [m], velocities [m/s]
ATOL = np.array([1e-9, 1e-6] * 4)


def simulate_ivp(cond, params, *, static_s=0.005, t_max_s=0.2, method='RK45', rtol=RTOL,
                 atol=ATOL, rhs_factory=PythonRhs):
    """
    Integrate one trial; return a dict of impact time [s], impact velocity [m/s] and counts.

    ``rhs_factory(params, aux)`` gives the right-hand side ``f(t, y)`` (default: the Python
    transcription); ``nfev`` counts its evaluations in both phases.
    """
    y0, aux = static_state(params, cond)
    free_jaw = (int(aux[L.FLAGS]) & L.FREE_JAW) != 0
    i_pos = L.MANDIBLE_POSITION if free_jaw else L.LOWER_BAR_POSITION
    i_vel = L.MANDIBLE_VELOCITY if free_jaw else L.LOWER_BAR_VELOCITY

    held = aux.copy()
    held[L.RELEASED] = 0.0
    n_static = int(round(static_s / DT_S))
    t0 = -n_static * DT_S
    s1 = solve_ivp(rhs_factory(params, held), (t0, 0.0), y0, method=method, rtol=rtol,
                   atol=atol, t_eval=t0 + DT_S * np.arange(n_static + 1))

    released = aux.copy()
    released[L.RELEASED] = 1.0

    def impact(t, y):
        return y[i_pos] - cond.travel_m
    impact.terminal = True
    impact.direction = 1

    n_out = int(np.ceil(t_max_s / DT_S))
    with warnings.catch_warnings():
        # a trial step that overflows (inf from an exp) is rejected by the error control
        warnings.simplefilter('ignore', RuntimeWarning)
        s2 = solve_ivp(rhs_factory(params, released), (0.0, t_max_s), s1.y[:, -1],
                       method=method, rtol=rtol, atol=atol, events=impact,
                       t_eval=DT_S * np.arange(1, n_out + 1))
    if s2.t_events[0].size:
        t_imp = float(s2.t_events[0][0])
        v_imp = float(s2.y_events[0][0][i_vel])
    else:
        t_imp = v_imp = float('nan')
    return {'impact_time_s': t_imp, 'impact_velocity_m_s': v_imp,
            'nfev': int(s1.nfev + s2.nfev), 'rows': int(s1.t.size + s2.t.size),
            'simulated_s': float(static_s + (t_imp if np.isfinite(t_imp) else t_max_s))}
