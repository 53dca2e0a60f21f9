"""Bounded Nelder-Mead: optimize in an unbounded space mapped onto the parameter bounds."""

from __future__ import annotations

import numpy as np


def to_unbounded(x, lo, hi):
    """Map values inside [lo, hi] to the real line (logit)."""
    u = np.clip((np.asarray(x) - lo) / (hi - lo), 1e-9, 1 - 1e-9)
    return np.log(u / (1.0 - u))


def to_bounded(z, lo, hi):
    """Inverse of ``to_unbounded``: always strictly inside the bounds."""
    return lo + (hi - lo) / (1.0 + np.exp(-np.asarray(z)))
