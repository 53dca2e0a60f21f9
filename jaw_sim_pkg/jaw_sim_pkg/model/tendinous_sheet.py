"""
Tendinous sheet: nonlinear elastic (exponential toe) with linear damping, in series.

Strain is measured from the rest length; the curve reaches Fmax at ``strain_at_fmax``:
F = Fmax (exp(shape x) - 1) / (exp(shape) - 1), x = strain / strain_at_fmax.

``linear_fraction`` (0 in the paper's model) mixes in a linear law, F = Fmax x, with that
weight: the model-form alternative of a sheet whose toe region is shorter than the paper's
exponential (the mismatch finder's ``tendon_toe_law`` candidate).  The curve still reaches
Fmax at ``strain_at_fmax`` for every fraction.
"""

import math

from ._jit import njit


@njit
def elastic_force(length_m, rest_length_m, strain_at_fmax, shape, fmax_n, linear_fraction=0.0):
    """Elastic force of the sheet [N] at ``length_m``; zero when slack."""
    x = (length_m / rest_length_m - 1.0) / strain_at_fmax
    if x <= 0.0:
        return 0.0
    f_exp = (math.exp(shape * x) - 1.0) / (math.exp(shape) - 1.0)
    if linear_fraction == 0.0:
        return fmax_n * f_exp
    return fmax_n * ((1.0 - linear_fraction) * f_exp + linear_fraction * x)


@njit
def force(length_m, velocity_m_s, rest_length_m, strain_at_fmax, shape, fmax_n, damping_n_s_m,
          linear_fraction=0.0):
    """Total sheet force [N]: elastic plus damping while taut, never pushing."""
    f_el = elastic_force(length_m, rest_length_m, strain_at_fmax, shape, fmax_n, linear_fraction)
    if length_m <= rest_length_m:
        return 0.0
    f = f_el + damping_n_s_m * velocity_m_s
    return f if f > 0.0 else 0.0


@njit
def length_at_force(force_n, rest_length_m, strain_at_fmax, shape, fmax_n, linear_fraction=0.0):
    """Inverse of the elastic curve: the sheet length [m] that carries ``force_n`` statically."""
    if force_n <= 0.0:
        return rest_length_m
    if linear_fraction == 0.0:
        x = math.log(1.0 + force_n / fmax_n * (math.exp(shape) - 1.0)) / shape
        return rest_length_m * (1.0 + x * strain_at_fmax)
    # the law is convex and increasing in x: Newton from a point at or above the root descends
    # monotonically onto it; both one-term solutions lie at or above it
    lam = linear_fraction
    f_rel = force_n / fmax_n
    x = f_rel / lam
    if lam < 1.0:
        x_exp = math.log(1.0 + f_rel / (1.0 - lam) * (math.exp(shape) - 1.0)) / shape
        x = min(x, x_exp)
    e1 = math.exp(shape) - 1.0
    for _ in range(50):
        g = (1.0 - lam) * (math.exp(shape * x) - 1.0) / e1 + lam * x - f_rel
        dg = (1.0 - lam) * shape * math.exp(shape * x) / e1 + lam
        step = g / dg
        x -= step
        if abs(step) <= 1e-15 * (1.0 + x):
            break
    return rest_length_m * (1.0 + x * strain_at_fmax)
