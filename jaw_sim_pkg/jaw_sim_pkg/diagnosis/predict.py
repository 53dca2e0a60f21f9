"""Model predictions of the recorded signals, through the sensors and filters of the data."""

from __future__ import annotations

import numpy as np

from ..mechanisms.base import Mechanism, fill_tables, table_times
from ..model import sensors, simulate_batch
from ..model.parameters import INDEX
from .dataset import PRE_S, ConditionData, velocity


def mechanism_hooks(mechanism: Mechanism | None, values: dict | None, conditions):
    """Per-trial aux hooks carrying a mechanism's time tables (None where it has none)."""
    if mechanism is None:
        return None
    hooks = []
    for c in conditions:
        tables = mechanism.tables(values, c, table_times())
        hooks.append(None if tables is None else (lambda aux, tb=tables: fill_tables(aux, tb)))
    return hooks if any(h is not None for h in hooks) else None


def sensor_view(t_s, force_true, position_true, params, dt_s):
    """Return what the strain gauge and the position sensor report of the true signals."""
    f = sensors.first_order_lag(force_true, dt_s, params[INDEX['strain_gauge_time_constant']])
    x = sensors.delay(position_true, dt_s, params[INDEX['position_sensor_delay']])
    return f, x


# One internal Radau step per 0.1 ms output step: impact velocities within 1e-4 of the
# converged ones, far below the recordings' noise, at half the cost of the default 2.
N_SUB = 1


def predict(data: list[ConditionData], params: np.ndarray, mechanism: Mechanism | None = None,
            values: dict | None = None) -> list[dict]:
    """Model force/position/velocity on each condition's grid (dicts keyed like SIGNALS)."""
    p = np.asarray(params, dtype=np.float64)
    if mechanism is not None:
        p = mechanism.apply(p, values)
    conds = [cd.condition for cd in data]
    t_max = max(cd.t_s[-1] for cd in data) + 1e-3
    dt = float(data[0].t_s[1] - data[0].t_s[0])
    trials = simulate_batch(conds, p, static_s=PRE_S + 2e-3, t_max_s=t_max, after_impact_s=t_max,
                            n_sub=N_SUB, aux_hooks=mechanism_hooks(mechanism, values, conds))
    out = []
    for cd, tr in zip(data, trials):
        # sensors act on the sampled truth (from the start of the hold, so lags start at rest)
        f_true = tr['f_output_n']
        x_true = tr['lower_bar_position_m']
        f_s, x_s = sensor_view(tr.t, f_true, x_true, p, dt)
        x_grid = np.interp(cd.t_s, tr.t, x_s)
        out.append({'force_n': np.interp(cd.t_s, tr.t, f_s), 'position_m': x_grid,
                    'velocity_m_s': velocity(x_grid, dt), 'trial': tr})
    return out
