"""
Pure-Python right-hand side of the jaw model: the baseline a user writes first.

A benchmark baseline is the one place where a second implementation of the physics is
legitimate: this module is a straightforward transcription of
``jaw_sim_pkg.model.dynamics.rhs`` (with ``fibre``, ``tendinous_sheet``, ``tooth_suspension``
and ``device``) into plain Python floats and the ``math`` module, with no numba, so that
``scipy.integrate.solve_ivp`` can be timed on it the way a user would first write it.  It is
*not* used by the rig, the fitting or the analysis, and it must agree with the numba kernels:
``bench/run.py`` asserts that at random states before it times anything, and
``tests/test_bench_baseline.py`` asserts it to 1e-9 so that it cannot rot.

Scope: the paper's model, i.e. every candidate mechanism parameter at zero, no ablation flag
(the free-jaw flag is supported), no plug-in time tables and the exact device model
(``RESISTANCE_MODE`` 0).  ``PythonRhs`` raises ValueError for anything else rather than
silently computing something different.
"""

from __future__ import annotations

import math

import numpy as np

from jaw_sim_pkg.model import Condition, defaults, dynamics, static_state
from jaw_sim_pkg.model import layout as L
from jaw_sim_pkg.model.parameters import INDEX, MECHANISM_PARAMETERS

# mechanism parameters that are not switches (their value only matters when another is on)
_NOT_SWITCHES = ('short_range_extent', 'reflex_latency', 'reflex_time_constant',
                 'deactivation_time_constant')
_EXP_MAX = 709.78   # math.exp overflows above this; numba's exp returns inf there


def _exp(x):
    """Return math.exp(x), or inf where it overflows (as the numba kernels do)."""
    return math.exp(x) if x < _EXP_MAX else math.inf


class PythonRhs:
    """
    State derivative of one trial, ``f(t, y) -> dy``, in plain Python.

    ``p`` is a parameter vector (``model.parameters.NAMES`` order) and ``aux`` the trial's
    auxiliary vector from ``model.equilibrium.static_state`` (with ``aux[RELEASED]`` set as
    the phase of the trial requires).  ``calls`` counts the evaluations.
    """

    def __init__(self, p, aux):
        p = np.asarray(p, dtype=np.float64)
        aux = np.asarray(aux, dtype=np.float64)
        for name in MECHANISM_PARAMETERS:
            if name not in _NOT_SWITCHES and p[INDEX[name]] != 0.0:
                raise ValueError(f'the Python baseline covers the paper\'s model only; '
                                 f'mechanism parameter {name} = {p[INDEX[name]]:g} is not zero')
        flags = int(aux[L.FLAGS])
        if flags & ~L.FREE_JAW:
            raise ValueError(f'the Python baseline covers no ablation (flags = {flags})')
        if aux[L.HAS_TABLES] > 0.5 or aux[L.RESISTANCE_MODE] > 0.5:
            raise ValueError('the Python baseline covers neither the plug-in time tables nor '
                             'the rig\'s linearized resistance')
        self.p = {name: float(p[i]) for name, i in INDEX.items()}
        self.aux = aux
        self.free_jaw = bool(flags & L.FREE_JAW)
        self.calls = 0

    # --- muscle fibres (Otten 1987a) ---------------------------------------------------------
    def fibre_force(self, l_fibre_m, v_fibre_m_s, recruitment, vmax_m_s, k, fmax_n, l_opt_m):
        """Return the fibre force [N]: active (force-length x force-velocity) plus passive."""
        p = self.p
        ln = l_fibre_m / l_opt_m
        if ln <= 0.0:
            fl = 0.0
        else:
            fl = math.exp(-abs((ln ** p['fl_b'] - 1.0) / p['fl_s']) ** p['fl_a'])
        u = -v_fibre_m_s / vmax_m_s
        if u >= 0.0:
            fv = 0.0 if u >= 1.0 else (1.0 - u) / (1.0 + u / k)
        else:
            a = p['fv_eccentric_asymptote']
            c = p['fv_eccentric_slope_ratio'] * (1.0 + 1.0 / k) / (a - 1.0)
            fv = a - (a - 1.0) / (1.0 - c * u)
        active = recruitment * fmax_n * fl * fv
        if ln <= p['passive_slack_length']:
            passive = 0.0
        else:
            passive = fmax_n * (p['passive_scale'] * (
                _exp(p['passive_stiffness'] * (ln - p['passive_slack_length'])) - 1.0))
        return active + passive

    # --- tendinous sheet ---------------------------------------------------------------------
    def sheet_force(self, length_m, velocity_m_s, rest_length_m, fmax_n):
        """Return the sheet force [N]: exponential elastic plus damping, never pushing."""
        p = self.p
        if length_m <= rest_length_m:
            return 0.0
        x = (length_m / rest_length_m - 1.0) / p['tendon_strain_at_fmax']
        shape = p['tendon_shape']
        f_el = 0.0 if x <= 0.0 else fmax_n * (_exp(shape * x) - 1.0) / (math.exp(shape) - 1.0)
        f = f_el + p['tendon_damping'] * velocity_m_s
        return f if f > 0.0 else 0.0

    # --- unloading device ----------------------------------------------------------------------
    def resistance(self, t_s, x_bar_m, v_bar_m_s):
        """Return Fresistance [N] of the released device (offset, magnet, vibration, end)."""
        p, aux = self.p, self.aux
        t_rel = t_s - aux[L.T_RELEASE]
        if t_rel < 0.0:
            t_rel = 0.0
        f_start = aux[L.FSTART]
        off = p['device_offset_force']
        f_mag = (f_start - off) * math.exp(-t_rel / p['device_magnet_time_constant'])
        if p['device_magnet_gap'] > 0.0 and x_bar_m > 0.0:
            f_mag /= (1.0 + x_bar_m / p['device_magnet_gap']) ** 2
        f = off + f_mag
        f += (p['device_vibration_amplitude'] * f_start
              * math.exp(-t_rel / p['device_vibration_time_constant'])
              * math.sin(2.0 * math.pi * p['device_vibration_frequency'] * t_rel))
        pen = x_bar_m - aux[L.TRAVEL]
        if pen > 0.0:
            f_end = p['device_end_stiffness'] * pen ** 1.5 * (
                1.0 + 1.5 * p['device_end_damping'] * v_bar_m_s)
            if f_end > 0.0:
                f += f_end
        return f

    # --- the system ----------------------------------------------------------------------------
    def __call__(self, t_s, y):
        """Return dy/dt at time ``t_s`` [s] and state ``y`` (layout.N_STATE) as a numpy array."""
        self.calls += 1
        p, aux = self.p, self.aux
        released = aux[L.RELEASED] > 0.5
        d, vm, xb, vb, lf_c, vf_c, lf_o, vf_o = (float(v) for v in y)

        # closers shorten 1:1 with closing, openers lengthen 1:1
        lt_c = aux[L.CLOSER_MTU_STATIC] - d - lf_c
        ff_c = self.fibre_force(lf_c, vf_c, aux[L.CLOSER_RECRUITMENT], aux[L.CLOSER_VMAX],
                                aux[L.CLOSER_K], p['closer_fmax'],
                                p['closer_optimal_fibre_length'])
        ft_c = self.sheet_force(lt_c, -vm - vf_c, p['closer_tendon_rest_length'],
                                p['closer_fmax'])
        lt_o = aux[L.OPENER_MTU_STATIC] + d - lf_o
        ff_o = self.fibre_force(lf_o, vf_o, aux[L.OPENER_RECRUITMENT], aux[L.OPENER_VMAX],
                                aux[L.OPENER_K], p['opener_fmax'],
                                p['opener_optimal_fibre_length'])
        ft_o = self.sheet_force(lt_o, vm - vf_o, p['opener_tendon_rest_length'],
                                p['opener_fmax'])

        # bite force in the tooth suspension (a free jaw loses it at the release)
        f_out = 0.0
        if not (self.free_jaw and released):
            compression = aux[L.SUSPENSION_PRECOMPRESSION] + d - xb
            if compression > 0.0:
                f_out = max(p['tooth_suspension_stiffness'] * compression, 0.0)

        dy = np.zeros(L.N_STATE)
        dy[L.MANDIBLE_POSITION] = vm
        dy[L.MANDIBLE_VELOCITY] = (ft_c - ft_o - f_out) / p['mandible_mass']
        if released and not self.free_jaw:
            dy[L.LOWER_BAR_POSITION] = vb
            dy[L.LOWER_BAR_VELOCITY] = (f_out - self.resistance(t_s, xb, vb)) / p['lower_bar_mass']
        dy[L.CLOSER_FIBRE_LENGTH] = vf_c
        dy[L.CLOSER_FIBRE_VELOCITY] = (ft_c - ff_c) / p['closer_internal_mass']
        dy[L.OPENER_FIBRE_LENGTH] = vf_o
        dy[L.OPENER_FIBRE_VELOCITY] = (ft_o - ff_o) / p['opener_internal_mass']
        return dy


# --- the agreement check (bench/run.py before timing; tests/test_bench_baseline.py) ------------
CHECK_CONDITIONS = (
    dict(fstart_n=100.0, mouth_opening_m=0.0335, travel_m=0.0037),
    dict(fstart_n=40.0, mouth_opening_m=0.0245, travel_m=0.0011),
    dict(fstart_n=100.0, mouth_opening_m=0.0245, travel_m=0.0037),
    dict(fstart_n=80.0, mouth_opening_m=0.0305, travel_m=0.0024),
    dict(fstart_n=100.0, mouth_opening_m=0.0335, travel_m=0.008, free_jaw=True),
)
# spread of the random states around each static bite: positions [m], velocities [m/s]
STATE_SPREAD = np.array([2e-3, 0.3, 2e-3, 0.3, 2e-3, 0.3, 2e-3, 0.3])


def max_relative_difference(n_states: int = 400, seed: int = 0, params=None) -> float:
    """
    Return the largest difference between this rhs and ``model.dynamics.rhs``.

    At ``n_states`` random states around the static bite of each of ``CHECK_CONDITIONS``,
    held and released, at random times (a third of them with the lower bar on its end
    stop), the difference of each derivative component is taken relative to its magnitude
    (floored at 1 m/s or 1 m/s^2, far below the typical 0.3 m/s and 1e3 m/s^2).
    """
    p = defaults() if params is None else np.asarray(params, dtype=np.float64)
    rng = np.random.default_rng(seed)
    worst = 0.0
    expected = np.empty(L.N_STATE)
    for kw in CHECK_CONDITIONS:
        cond = Condition(**kw)
        y0, aux = static_state(p, cond)
        for released in (0.0, 1.0):
            aux[L.RELEASED] = released
            f = PythonRhs(p, aux)
            for i in range(n_states):
                y = y0 + STATE_SPREAD * rng.standard_normal(L.N_STATE)
                if i % 3 == 0:
                    y[L.LOWER_BAR_POSITION] = cond.travel_m + abs(3e-4 * rng.standard_normal())
                t_s = float(rng.uniform(-0.005, 0.03))
                got = f(t_s, y)
                dynamics.rhs(t_s, y, p, aux, expected)
                err = np.abs(got - expected) / np.maximum(np.abs(expected), 1.0)
                worst = max(worst, float(np.max(err)))
    return worst
