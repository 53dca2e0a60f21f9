"""The stiff spring between mandible and lower bar that stands for the dental suspension."""

from ._jit import njit


@njit
def force(compression_m, stiffness_n_m, compression_rate_m_s=0.0, damping_n_s_m=0.0):
    """
    Bite force [N] carried by the suspension at ``compression_m``; teeth cannot pull.

    The paper's suspension is a pure spring; ``damping_n_s_m`` > 0 adds the viscous part of
    a viscoelastic periodontal ligament (a candidate mechanism).
    """
    if compression_m <= 0.0:
        return 0.0
    f = stiffness_n_m * compression_m + damping_n_s_m * compression_rate_m_s
    return f if f > 0.0 else 0.0


@njit
def compression_at_force(force_n: float, stiffness_n_m: float) -> float:
    """Return the static pre-compression [m] of the suspension under ``force_n``."""
    return max(force_n, 0.0) / stiffness_n_m
