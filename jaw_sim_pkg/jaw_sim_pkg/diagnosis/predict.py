"""Model predictions of the recorded signals, through the sensors and filters of the data."""

from __future__ import annotations

import numpy as np

from ..mechanisms.base import Mechanism, fill_tables, table_times
from ..model import sensors, simulate_batch
from ..model.parameters import INDEX
from .dataset import POST_IMPACT_S, PRE_S, SIGNALS, ConditionData, velocity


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


# One internal Radau step per 0.1 ms output step (the model's default): impact velocities
# within 2e-4 of the converged ones, far below the recordings' noise.
N_SUB = 1
# integrate this long past each trial's own impact: the recordings' window plus a margin for
# a model whose impact comes earlier than the data's (beyond it the last value holds)
AFTER_IMPACT_S = POST_IMPACT_S + 3e-3


def predict(data: list[ConditionData], params: np.ndarray, mechanism: Mechanism | None = None,
            values: dict | None = None, signals=SIGNALS) -> list[dict]:
    """
    Model the recorded signals on each condition's grid (dicts keyed like SIGNALS).

    ``signals`` limits the work to what the caller reads (the fit's inner loop needs no
    velocity, whose smoothing costs a fifth of a prediction).  Each trial is integrated to
    ``AFTER_IMPACT_S`` past its own impact: the recordings end ``POST_IMPACT_S`` after theirs.
    """
    p = np.asarray(params, dtype=np.float64)
    if mechanism is not None:
        p = mechanism.apply(p, values)
    conds = [cd.condition for cd in data]
    t_max = max(cd.t_s[-1] for cd in data) + 1e-3
    dt = float(data[0].t_s[1] - data[0].t_s[0])
    trials = simulate_batch(conds, p, static_s=PRE_S + 2e-3, t_max_s=t_max,
                            after_impact_s=AFTER_IMPACT_S, n_sub=N_SUB,
                            aux_hooks=mechanism_hooks(mechanism, values, conds))
    out = []
    for cd, tr in zip(data, trials):
        # sensors act on the sampled truth (from the start of the hold, so lags start at rest)
        f_s, x_s = sensor_view(tr.t, tr['f_output_n'], tr['lower_bar_position_m'], p, dt)
        x_grid = np.interp(cd.t_s, tr.t, x_s)
        row = {'force_n': np.interp(cd.t_s, tr.t, f_s), 'position_m': x_grid, 'trial': tr}
        if 'velocity_m_s' in signals:
            row['velocity_m_s'] = velocity(x_grid, dt)
        out.append(row)
    return out
