"""
Lumped muscle fibres after Otten (1987a): active force-length, force-velocity, passive force.

All lengths are normalized by the optimal fibre length (1 = optimal), forces by the maximal
isometric force Fmax, velocities by the recruitment-dependent maximal shortening velocity.
"""

import math

from ._jit import njit


@njit
def active_force_length(l_norm, a, b, s):
    """Otten's active force-length curve exp(-|(l^b - 1)/s|^a), 1 at the optimal length."""
    if l_norm <= 0.0:
        return 0.0
    return math.exp(-abs((l_norm ** b - 1.0) / s) ** a)


# Gauss-Hermite nodes and weights (probabilists', 5 points) for a normal spread of lengths
_GH_X = (-2.8569700138728056, -1.3556261799742659, 0.0, 1.3556261799742659, 2.8569700138728056)
_GH_W = (0.011257411327720691, 0.22207592200561266, 0.5333333333333333, 0.22207592200561266,
         0.011257411327720691)


@njit
def active_force_length_spread(l_norm, a, b, s, spread):
    """
    Active force-length of fibres whose sarcomere lengths spread normally (relative SD).

    With ``spread`` = 0 this is Otten's curve; a spread flattens and widens it (Fig. A1's
    "Gaussian spread in sarcomere length in parallel muscle fibers").
    """
    if spread == 0.0:
        return active_force_length(l_norm, a, b, s)
    f = 0.0
    for i in range(5):
        f += _GH_W[i] * active_force_length(l_norm * (1.0 + spread * _GH_X[i]), a, b, s)
    return f


@njit
def force_velocity(u, k, ecc_asymptote, ecc_slope_ratio):
    """
    Force-velocity factor for the normalized shortening velocity u = v_short / Vmax.

    Shortening (u >= 0): Hill's hyperbola (1 - u) / (1 + u/k), zero beyond Vmax.
    Lengthening (u < 0): f = A - (A - 1) / (1 + c w), w = -u, rising to the asymptote A;
    c is chosen so the slope at v = 0 is ``ecc_slope_ratio`` times the concentric slope
    (1 + 1/k), which keeps the curve continuous in value and, for a ratio of 1, in slope.
    """
    if u >= 0.0:
        if u >= 1.0:
            return 0.0
        return (1.0 - u) / (1.0 + u / k)
    c = ecc_slope_ratio * (1.0 + 1.0 / k) / (ecc_asymptote - 1.0)
    return ecc_asymptote - (ecc_asymptote - 1.0) / (1.0 - c * u)


@njit
def passive_force(l_norm, slack, stiffness, scale):
    """Exponential passive force-length curve of the fibres, in units of Fmax."""
    if l_norm <= slack:
        return 0.0
    return scale * (math.exp(stiffness * (l_norm - slack)) - 1.0)


@njit
def interpolate_fibre_type(type2_fraction, slow_value, fast_value):
    """Linear interpolation by fibre-type composition, as the paper does for k and Vmax."""
    return slow_value + type2_fraction * (fast_value - slow_value)


@njit
def vmax_of_recruitment(vmax_full, recruitment, floor):
    """
    Maximal shortening velocity attainable at a recruitment level (Julian and Moss 1981).

    Vmax(R) = Vmax (floor + (1 - floor) R): full Vmax at full recruitment, a fraction
    ``floor`` of it as recruitment goes to zero.  The exact Otten (1987a) relationship is not
    in the seed text; this linear form and its floor are reconstructed.
    """
    return vmax_full * (floor + (1.0 - floor) * recruitment)
