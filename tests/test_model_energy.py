"""Free-jaw energy bookkeeping: kinetic + elastic energy change = fibre work - sheet damping."""

import numpy as np
import pytest
from scipy.integrate import quad, trapezoid

from jaw_sim_pkg.model import Condition, simulate, tendinous_sheet
from jaw_sim_pkg.model.parameters import INDEX, defaults


def _sheet_energy(length, muscle, p):
    rest = p[INDEX[f'{muscle}_tendon_rest_length']]
    if length <= rest:
        return 0.0
    return quad(lambda x: tendinous_sheet.elastic_force(
        x, rest, p[INDEX['tendon_strain_at_fmax']], p[INDEX['tendon_shape']],
        p[INDEX[f'{muscle}_fmax']]), rest, length, epsabs=1e-13)[0]


@pytest.mark.parametrize('fstart', [40.0, 100.0])
def test_free_jaw_energy_balance(fstart):
    p = defaults()
    tr = simulate(Condition(fstart, 0.0335, 0.006, free_jaw=True), p, dt_s=2e-5, n_sub=2)
    m = tr.t >= 0
    t = tr.t[m]

    def energy(i):
        e = 0.5 * p[INDEX['mandible_mass']] * tr['mandible_velocity_m_s'][m][i] ** 2
        for mus in ('closer', 'opener'):
            v_internal = tr[f'{mus}_fibre_velocity_m_s'][m][i]
            e += 0.5 * p[INDEX[f'{mus}_internal_mass']] * v_internal ** 2
            e += _sheet_energy(tr[f'{mus}_tendon_length_m'][m][i], mus, p)
        return e

    # power delivered by the fibres to the internal masses, and lost in the sheets' damping
    power = np.zeros_like(t)
    for mus in ('closer', 'opener'):
        f_fibre = tr[f'{mus}_active_force_n'][m] + tr[f'{mus}_passive_force_n'][m]
        power -= f_fibre * tr[f'{mus}_fibre_velocity_m_s'][m]
        power -= p[INDEX['tendon_damping']] * tr[f'{mus}_tendon_velocity_m_s'][m] ** 2
    work = trapezoid(power, t)
    d_energy = energy(-1) - energy(0)
    kinetic = 0.5 * p[INDEX['mandible_mass']] * tr['mandible_velocity_m_s'][m][-1] ** 2
    assert kinetic > 0.005    # the jaw really moved
    assert d_energy == pytest.approx(work, rel=2e-3, abs=1e-6)
