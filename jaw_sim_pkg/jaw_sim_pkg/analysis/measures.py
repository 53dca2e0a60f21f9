"""
Derived measures of one unloading trial, each with its standard uncertainty (1 SD).

All times are from the release (t = 0), SI throughout:

- time from release to zero bite force, and the lower bar's travel at that instant;
- the force decay profile: times at which the bite force first falls to 90 %, 50 % and
  10 % of its value at release, and the 90-10 % decay time;
- the impact: time at which the lower bar reaches the end stop (its travel distance) and its
  velocity then, estimated from the *noisy position signal*.

The impact velocity comes from a local polynomial (a one-sided Savitzky-Golay fit) of the
position over the last ``IMPACT_WINDOW_S`` before the bar reaches the end stop, evaluated
where the fit reaches the travel distance.  Its uncertainty is propagated from the fit's
residuals (delta method, including the uncertain crossing time).  Plain differencing of the
samples, as in ``plain_impact_velocity``, overestimates the impact velocity: the peak of a
differenced noisy signal is the peak of the noise too (the paper's Discussion).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.signal import savgol_filter

ZERO_FORCE_FRACTION = 0.01     # "zero force": below 1 % of the force at release (as `summary`)
ZERO_FORCE_NOISE_SDS = 3.0     # ... and below 3 noise SDs, so noise alone cannot make zero
DECAY_FRACTIONS = (0.9, 0.5, 0.1)
IMPACT_WINDOW_S = 1.5e-3       # fit window before the impact (bias <= 3 mm/s on the model's
IMPACT_ORDER = 2               # 48 trajectories; SD ~5 mm/s at 2 um position noise)
PLAIN_WINDOW_S = 1e-3          # plain differencing: peak of the differences in the last 1 ms
CROSSING_HALF_WINDOW = 3       # samples each side of a level crossing for its local line
NOISE_WINDOW_S = 3e-3          # hold before the release used to estimate the noise
SMOOTH_WINDOW_S = 1e-3         # Savitzky-Golay window of the velocity trace (figures)
# measures that are settings or diagnostics, not estimates: no uncertainty column
NO_SD = ('force_noise_sd_n', 'position_noise_sd_m', 'zero_force_level_n',
         'plain_impact_velocity_m_s')


@dataclasses.dataclass(frozen=True)
class Estimate:
    """A value with its standard uncertainty (1 SD); NaN when the trial does not give it."""

    value: float
    sd: float

    def __iter__(self):
        yield self.value
        yield self.sd


NAN = Estimate(math.nan, math.nan)


def noise_sd(t_s: np.ndarray, y: np.ndarray, window_s: float = NOISE_WINDOW_S) -> float:
    """
    Estimate the white-noise SD of a signal from the last ``window_s`` before the release.

    The bite force ramps (or holds) there, and the ramp may begin inside the window, so a
    parabola is taken out first.
    """
    m = (t_s < 0.0) & (t_s >= -window_s)
    if m.sum() < 8:
        return math.nan
    tt, yy = t_s[m], y[m]
    coef = np.polyfit(tt - tt.mean(), yy, 2)
    return float(np.std(yy - np.polyval(coef, tt - tt.mean()), ddof=3))


def _line_crossing(t, y, k, level, half=CROSSING_HALF_WINDOW):
    """Time at which a local straight line through samples around k crosses ``level``."""
    lo, hi = max(k - half, 0), min(k + half + 1, len(t))
    tt, yy = t[lo:hi], y[lo:hi]
    if len(tt) < 3:
        return Estimate(float(t[k]), math.nan)
    tc = tt.mean()
    A = np.vstack([np.ones_like(tt), tt - tc]).T
    beta, *_ = np.linalg.lstsq(A, yy, rcond=None)
    if beta[1] == 0.0:
        return Estimate(float(t[k]), math.nan)
    res = yy - A @ beta
    s2 = float(res @ res) / max(len(tt) - 2, 1)
    cov = s2 * np.linalg.inv(A.T @ A)
    t0 = tc + (level - beta[0]) / beta[1]
    # t0 = tc + (level - b0) / b1: gradient with respect to (b0, b1)
    g = np.array([-1.0 / beta[1], -(level - beta[0]) / beta[1] ** 2])
    sd = math.sqrt(max(float(g @ cov @ g), 0.0))
    if not (tt[0] - (tt[1] - tt[0]) <= t0 <= tt[-1] + (tt[1] - tt[0])):
        t0 = float(t[k])
    return Estimate(float(t0), sd)


def first_fall(t_s, force_n, level, t_from=0.0) -> Estimate:
    """
    Return the first time after ``t_from`` at which the force falls below ``level``.

    The crossing is looked for in a lightly smoothed force (7 samples, quadratic), so that a
    single noise dip does not count, then placed by a local line through the raw samples.
    """
    smooth = force_n
    if len(force_n) >= 7:
        smooth = savgol_filter(force_n, 7, 2, mode='interp')
    idx = np.nonzero((t_s > t_from) & (smooth < level))[0]
    if not idx.size:
        return NAN
    return _line_crossing(t_s, force_n, int(idx[0]), level)


def value_at(t_s, y, t0: Estimate, half_window_s=5e-4, order=2) -> Estimate:
    """Value of a noisy signal at an uncertain instant ``t0`` by a local polynomial fit."""
    if not math.isfinite(t0.value):
        return NAN
    m = np.abs(t_s - t0.value) <= half_window_s
    if m.sum() < order + 3:
        return NAN
    tt, yy = t_s[m] - t0.value, y[m]
    A = np.vander(tt, order + 1, increasing=True)
    beta, *_ = np.linalg.lstsq(A, yy, rcond=None)
    res = yy - A @ beta
    s2 = float(res @ res) / max(len(tt) - order - 1, 1)
    cov = s2 * np.linalg.inv(A.T @ A)
    slope = beta[1]
    sd_t = t0.sd if math.isfinite(t0.sd) else 0.0
    return Estimate(float(beta[0]), math.sqrt(cov[0, 0] + (slope * sd_t) ** 2))


def smooth_velocity(t_s, position_m, window_s=SMOOTH_WINDOW_S, order=3) -> np.ndarray:
    """Velocity trace [m/s] of a noisy position: centred Savitzky-Golay derivative."""
    dt = float(np.median(np.diff(t_s)))
    n = max(int(round(window_s / dt)) | 1, order + 2 | 1)
    if len(position_m) < n:
        return np.gradient(position_m, t_s)
    return savgol_filter(position_m, n, order, deriv=1, delta=dt, mode='interp')


@dataclasses.dataclass(frozen=True)
class Impact:
    """The lower bar reaching the end stop: when, how fast, and from which fit."""

    time: Estimate            # s from release
    velocity: Estimate        # m/s, positive = closing
    samples: int              # samples in the fit window
    noise_sd_m: float         # position noise propagated (fit residual or hold, the larger)


def _rough_crossing(t_s, position_m, travel_m, t_from):
    """Index of the first sample at or beyond the travel in a lightly smoothed position."""
    smooth = position_m
    if len(position_m) >= 7:
        smooth = savgol_filter(position_m, 7, 2, mode='interp')
    idx = np.nonzero((t_s > t_from) & (smooth >= travel_m))[0]
    return int(idx[0]) if idx.size else None


def impact(t_s, position_m, travel_m, window_s=IMPACT_WINDOW_S, order=IMPACT_ORDER,
           t_from=0.0, noise_sd_m=math.nan) -> Impact | None:
    """
    Estimate the impact time and velocity from a noisy position signal.

    Fits a polynomial of ``order`` to the samples of the last ``window_s`` before the bar
    reaches ``travel_m`` (one-sided: after the impact the end stop decelerates the bar), then
    solves fit = travel for the impact time and takes the fit's slope there.  None when the
    bar never reaches the travel.  ``noise_sd_m``, the position noise seen while the
    solenoid held the bar, steadies the residual's estimate of the noise (a dozen samples):
    the larger of the two is propagated.
    """
    t_s = np.asarray(t_s, dtype=float)
    x = np.asarray(position_m, dtype=float)
    kc = _rough_crossing(t_s, x, travel_m, t_from)
    if kc is None:
        return None
    # samples strictly before the crossing sample: none of them felt the end stop
    m = (t_s < t_s[kc]) & (t_s >= t_s[kc] - window_s) & (t_s > t_from)
    n = int(m.sum())
    if n < order + 3:
        return None
    t_ref = float(t_s[kc])
    tt, xx = t_s[m] - t_ref, x[m]
    A = np.vander(tt, order + 1, increasing=True)
    beta, *_ = np.linalg.lstsq(A, xx, rcond=None)
    res = xx - A @ beta
    s2 = float(res @ res) / max(n - order - 1, 1)
    if math.isfinite(noise_sd_m):
        s2 = max(s2, noise_sd_m ** 2)
    cov = s2 * np.linalg.inv(A.T @ A)
    poly = np.polynomial.Polynomial(beta)
    d1, d2 = poly.deriv(1), poly.deriv(2)
    # Newton from the crossing sample: the root lies within about a sample of it
    tau = 0.0
    for _ in range(20):
        slope = d1(tau)
        if slope <= 0.0:
            return None
        step = (poly(tau) - travel_m) / slope
        tau -= step
        if abs(step) < 1e-12:
            break
    v = float(d1(tau))
    powers = np.arange(order + 1)
    phi = tau ** powers
    dphi = np.where(powers >= 1, powers * tau ** np.maximum(powers - 1, 0), 0.0)
    # v = p'(tau*) with tau* from p(tau*) = travel: dv/dbeta = phi' - p''/p' * phi
    g_v = dphi - float(d2(tau)) / v * phi
    g_t = -phi / v
    sd_v = math.sqrt(max(float(g_v @ cov @ g_v), 0.0))
    sd_t = math.sqrt(max(float(g_t @ cov @ g_t), 0.0))
    return Impact(Estimate(t_ref + tau, sd_t), Estimate(v, sd_v), n, math.sqrt(s2))


def plain_impact_velocity(t_s, position_m, travel_m, window_s=PLAIN_WINDOW_S,
                          t_from=0.0) -> float:
    """
    Return the impact velocity as plain differentiation gives it [m/s].

    The peak of the sample-to-sample differences of the position in the last ``window_s``
    before the first sample at the travel: what a velocity trace from differencing shows
    just before the impact.  Kept to show its bias, not to be used.
    """
    t_s = np.asarray(t_s, dtype=float)
    x = np.asarray(position_m, dtype=float)
    idx = np.nonzero((t_s > t_from) & (x >= travel_m))[0]
    if not idx.size:
        return math.nan
    k = int(idx[0])
    v = np.diff(x) / np.diff(t_s)            # v[j] between samples j and j + 1
    m = (t_s[1:] <= t_s[k]) & (t_s[1:] > t_s[k] - window_s) & (t_s[:-1] >= t_from)
    return float(v[m].max()) if m.any() else math.nan


def trial_measures(t_s, force_n, position_m, travel_m, force_at_release_n=None) -> dict:
    """
    Return every derived measure of one trial: name -> Estimate.

    ``force_at_release_n`` defaults to the force sample at the release.  The decay times and
    the zero force are looked for between the release and the impact: a trial whose bar
    reaches the end stop before the bite force reaches zero has NaN there (short travels).
    """
    t_s = np.asarray(t_s, dtype=float)
    f = np.asarray(force_n, dtype=float)
    x = np.asarray(position_m, dtype=float)
    k0 = int(np.searchsorted(t_s, 0.0))
    k0 = min(k0, len(t_s) - 1)
    f_rel = float(f[k0]) if force_at_release_n is None else float(force_at_release_n)
    sd_f = noise_sd(t_s, f)
    sd_x = noise_sd(t_s, x)
    out = {'force_at_release_n': Estimate(f_rel, sd_f),
           'force_noise_sd_n': Estimate(sd_f, math.nan),
           'position_noise_sd_m': Estimate(sd_x, math.nan)}
    imp = impact(t_s, x, travel_m, noise_sd_m=sd_x)
    # the decay is the bite force's fall while the bar travels: once the bar hits the end
    # stop the bite force rises again, and a later fall belongs to the bounce
    t_stop = imp.time.value if imp else math.inf
    decay = t_s <= t_stop
    for frac in DECAY_FRACTIONS:
        out[f'time_to_{int(round(frac * 100))}pct_s'] = first_fall(
            t_s[decay], f[decay], frac * f_rel)
    zero = ZERO_FORCE_FRACTION * f_rel
    if math.isfinite(sd_f):
        zero = max(zero, ZERO_FORCE_NOISE_SDS * sd_f)
    t_zero = first_fall(t_s[decay], f[decay], zero)
    out['zero_force_level_n'] = Estimate(zero, math.nan)
    out['time_to_zero_force_s'] = t_zero
    out['travel_at_zero_force_m'] = value_at(t_s, x, t_zero)
    t90, t10 = out['time_to_90pct_s'], out['time_to_10pct_s']
    out['decay_90_10_s'] = Estimate(t10.value - t90.value, math.hypot(t10.sd, t90.sd))
    out['impact_time_s'] = imp.time if imp else NAN
    out['impact_velocity_m_s'] = imp.velocity if imp else NAN
    out['plain_impact_velocity_m_s'] = Estimate(plain_impact_velocity(t_s, x, travel_m),
                                                math.nan)
    return out
