"""
Tendinous sheet: nonlinear elastic (exponential toe) with linear damping, in series.

Strain is measured from the rest length; the curve reaches Fmax at ``strain_at_fmax``:
F = Fmax (exp(shape x) - 1) / (exp(shape) - 1), x = strain / strain_at_fmax.
"""

import math

from ._jit import njit


@njit
def elastic_force(length_m, rest_length_m, strain_at_fmax, shape, fmax_n):
    """Elastic force of the sheet [N] at ``length_m``; zero when slack."""
    x = (length_m / rest_length_m - 1.0) / strain_at_fmax
    if x <= 0.0:
        return 0.0
    return fmax_n * (math.exp(shape * x) - 1.0) / (math.exp(shape) - 1.0)


@njit
def force(length_m, velocity_m_s, rest_length_m, strain_at_fmax, shape, fmax_n, damping_n_s_m):
    """Total sheet force [N]: elastic plus damping while taut, never pushing."""
    f_el = elastic_force(length_m, rest_length_m, strain_at_fmax, shape, fmax_n)
    if length_m <= rest_length_m:
        return 0.0
    f = f_el + damping_n_s_m * velocity_m_s
    return f if f > 0.0 else 0.0


@njit
def length_at_force(force_n, rest_length_m, strain_at_fmax, shape, fmax_n):
    """Inverse of the elastic curve: the sheet length [m] that carries ``force_n`` statically."""
    if force_n <= 0.0:
        return rest_length_m
    x = math.log(1.0 + force_n / fmax_n * (math.exp(shape) - 1.0)) / shape
    return rest_length_m * (1.0 + x * strain_at_fmax)
