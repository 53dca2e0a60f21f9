"""
The scalar kernel against its own outputs saved before its speed-ups (issue 15, kernel half).

``tests/data/scalar_kernel_48.npz`` holds what the reference kernel gave on the finder's
kind of batch before the kernel was made cheaper (the 48 conditions, registry parameters,
two internal steps per row): every trial's row count, impact time and velocity, and every
10th row (and the last) of the state and force channels.  A speed-up must reproduce them to
1e-9 of each channel's scale (the bound of the SIMD kernel's test); re-saving the file needs
a reason in the commit (``python tests/test_model_kernel_reference.py --write``).
"""

import pathlib
import sys

import numpy as np

from jaw_sim_pkg import model
from jaw_sim_pkg.model import layout as L
from jaw_sim_pkg.model.conditions import experiment_grid

REFERENCE = pathlib.Path(__file__).parent / 'data' / 'scalar_kernel_48.npz'
AGREE = 1e-9
# the finder's batch (diagnosis.predict): two internal steps per row, a 7 ms hold, 13 ms
# past each impact
BATCH = dict(static_s=0.007, after_impact_s=0.013, t_max_s=0.05, n_sub=2)
CHANNELS = ('time_s', 'f_output_n', 'f_resistance_n', 'mandible_position_m',
            'mandible_velocity_m_s', 'lower_bar_position_m', 'lower_bar_velocity_m_s',
            'closer_fibre_length_m', 'closer_fibre_velocity_m_s', 'opener_fibre_length_m',
            'opener_fibre_velocity_m_s', 'closer_tendon_force_n', 'opener_tendon_force_n',
            'mandible_acceleration_m_s2')
EVERY = 10


def _rows(n):
    return np.unique(np.r_[np.arange(0, n, EVERY), n - 1])


def _summary(trials):
    cols = [L.CH[c] for c in CHANNELS]
    n = np.array([tr.data.shape[0] for tr in trials])
    data = np.concatenate([tr.data[_rows(tr.data.shape[0])][:, cols] for tr in trials])
    return {'rows': n, 'data': data,
            'impact_time_s': np.array([tr.impact_time_s for tr in trials]),
            'impact_velocity_m_s': np.array([tr.impact_velocity_m_s for tr in trials]),
            'converged': np.array([tr.converged for tr in trials])}


def _batch(**kw):
    return model.simulate_batch(experiment_grid(), kernel='scalar', **dict(BATCH, **kw))


def test_scalar_kernel_reproduces_its_saved_outputs_within_1e_9():
    want = np.load(REFERENCE)
    got = _summary(_batch())
    np.testing.assert_array_equal(got['rows'], want['rows'])
    assert got['converged'].all() and want['converged'].all()
    for key in ('impact_time_s', 'impact_velocity_m_s'):
        rel = np.abs(got[key] / want[key] - 1.0)
        assert np.max(rel) <= AGREE, (key, np.max(rel))
    scale = np.maximum(np.max(np.abs(want['data']), axis=0), 1e-12)
    worst = np.max(np.abs(got['data'] - want['data']) / scale, axis=0)
    assert np.all(worst <= AGREE), dict(zip(CHANNELS, worst))


if __name__ == '__main__' and sys.argv[1:] == ['--write']:
    REFERENCE.parent.mkdir(exist_ok=True)
    np.savez_compressed(REFERENCE, **_summary(_batch()))
    print(f'wrote {REFERENCE} ({REFERENCE.stat().st_size} bytes)')
