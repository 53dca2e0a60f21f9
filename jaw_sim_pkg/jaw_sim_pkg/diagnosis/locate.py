"""
Locate a misfit: which signal, which time window, which conditions, and its signature.

For each condition and signal the residual (recording mean minus model) is expressed in units
of the noise floor and smoothed over 1 ms.  A misfit is where the smoothed residual stays
beyond ``Z_THRESHOLD`` for at least ``MIN_WINDOW_S``; the located window is the longest such
stretch of the signal with the largest excess, pooled over conditions.
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np

from .dataset import SIGNAL_WORDS, SIGNALS, ConditionData, phase_edges
from .refit import noise_scale

Z_THRESHOLD = 3.0
MIN_WINDOW_S = 1.0e-3
SMOOTH_S = 1.0e-3
GRID_S = 2.5e-4


@dataclasses.dataclass
class Location:
    signal: str
    t_start_s: float
    t_end_s: float
    conditions: list            # labels, worst first
    signature: str
    excess: float               # mean |z| in the window over the threshold conditions

    def as_dict(self) -> dict:
        return {'signal': SIGNAL_WORDS[self.signal], 't_start_ms': round(self.t_start_s * 1e3, 2),
                't_end_ms': round(self.t_end_s * 1e3, 2), 'conditions': self.conditions,
                'signature': self.signature}


def z_maps(data: list[ConditionData], prediction: list) -> dict:
    """Map each signal to (grid [s], z [conditions x grid]) of smoothed noise-scaled residuals."""
    t_end = max(cd.t_s[-1] for cd in data)
    t0 = min(cd.t_s[0] for cd in data)
    grid = np.arange(t0, t_end + 1e-12, GRID_S)
    out = {}
    for s in SIGNALS:
        z = np.full((len(data), grid.size), np.nan)
        for i, (cd, pr) in enumerate(zip(data, prediction)):
            dt = cd.t_s[1] - cd.t_s[0]
            r = (cd.mean(s) - pr[s]) / noise_scale(cd, s)
            k = max(1, int(round(SMOOTH_S / dt)))
            # a 1 ms mean: white sensor noise averages out, a systematic misfit does not (no
            # sqrt(k) rescaling: the between-subject part of the noise is not white)
            rs = np.convolve(r, np.ones(k) / k, mode='same')
            inside = (grid >= cd.t_s[0]) & (grid <= cd.t_s[-1])
            z[i, inside] = np.interp(grid[inside], cd.t_s, rs)
        out[s] = (grid, z)
    return out


def _runs(mask):
    """(start, end) index pairs of True runs."""
    d = np.diff(np.concatenate([[0], mask.astype(int), [0]]))
    return list(zip(np.nonzero(d == 1)[0], np.nonzero(d == -1)[0]))


def locate(data: list[ConditionData], prediction: list) -> Location | None:
    """Return the worst misfit beyond noise, or None when the model matches within noise."""
    with warnings.catch_warnings():     # conditions end at different times: nan beyond
        warnings.simplefilter('ignore', RuntimeWarning)
        return _locate(data, prediction)


def _locate(data, prediction):
    maps = z_maps(data, prediction)
    best = None
    for s, (grid, z) in maps.items():
        az = np.abs(z)
        # fraction of conditions beyond the threshold at each time, and their mean excess
        beyond = np.nan_to_num(az, nan=0.0) > Z_THRESHOLD
        frac = beyond.mean(axis=0)
        active = frac >= 0.25
        for a, b in _runs(active):
            if (b - a) * GRID_S < MIN_WINDOW_S:
                continue
            excess = float(np.nanmean(np.where(beyond[:, a:b], az[:, a:b], np.nan)))
            score = excess * (b - a) * frac[a:b].mean()
            if best is None or score > best[0]:
                best = (score, s, a, b, excess)
    if best is None:
        return None
    _, s, a, b, excess = best
    grid, z = maps[s]
    worst = np.argsort(-np.nanmean(np.abs(z[:, a:b]), axis=1))
    labels = [data[i].condition.label for i in worst[:4]]
    sig = signature(data, prediction, s, grid[a], grid[b - 1], z[:, a:b])
    return Location(s, float(grid[a]), float(grid[b - 1]), labels, sig, excess)


def footprint(data: list[ConditionData], before: list, after: list) -> Location | None:
    """
    Locate where a mechanism's refit improved the fit on a baseline refit.

    For a misfit spread too thinly over conditions and time for ``locate``'s threshold, which
    a candidate's information criterion finds instead.  Per signal, the improvement is the
    drop of the squared smoothed residual (noise units), summed over conditions; the window
    is the run around its peak above a quarter of the peak, on the signal with the largest
    total drop.  None when nothing improved.
    """
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', RuntimeWarning)
        zb, za = z_maps(data, before), z_maps(data, after)
        best = None
        for s in SIGNALS:
            grid, z0 = zb[s]
            # summed, not averaged, over conditions: late times, where only the longest
            # conditions still run, must not weigh as much as times where all do
            gain = np.nansum(z0 ** 2 - za[s][1] ** 2, axis=0)
            total = float(np.clip(gain, 0.0, None).sum())
            if total > 0.0 and (best is None or total > best[0]):
                best = (total, s, gain)
        if best is None:
            return None
        _, s, gain = best
        grid, z0 = zb[s]
        peak = int(np.argmax(gain))
        above = gain >= 0.25 * gain[peak]
        a = peak
        while a > 0 and above[a - 1]:
            a -= 1
        b = peak + 1
        while b < gain.size and above[b]:
            b += 1
        n_min = int(round(MIN_WINDOW_S / GRID_S))
        if b - a < n_min:                   # at least the locator's shortest window
            a = max(0, min(a, peak - n_min // 2))
            b = min(gain.size, a + n_min)
        zwin = z0[:, a:b]
        worst = np.argsort(-np.nanmean(np.abs(zwin), axis=1))
        labels = [data[i].condition.label for i in worst[:4]]
        sig = signature(data, before, s, grid[a], grid[b - 1], zwin)
        excess = float(np.nanmean(np.abs(zwin)))
        return Location(s, float(grid[a]), float(grid[b - 1]), labels, sig, excess)


def signature(data, prediction, signal, t0, t1, zwin) -> str:
    """Words for the misfit: direction, phase, and how it grows with the condition."""
    mean_z = np.nanmean(zwin, axis=1)
    sign = np.sign(np.nanmean(mean_z))
    word = SIGNAL_WORDS[signal]
    phases = phase_edges(data[0], prediction[0]['force_n'])
    mid = 0.5 * (t0 + t1)
    phase = next((k for k, (a, b) in phases.items() if a <= mid <= b), 'movement')
    if signal == 'force_n':
        direction = 'force stays higher than modelled' if sign > 0 else \
            'force falls faster than modelled'
    elif signal == 'position_m':
        direction = 'the bar is further than modelled' if sign > 0 else \
            'the bar lags behind the model'
    else:
        direction = 'the bar moves faster than modelled' if sign > 0 else \
            'the bar moves slower than modelled'
    text = f'{direction} in {t0 * 1e3:.1f}-{t1 * 1e3:.1f} ms ({phase} phase of the {word})'
    trends = []
    for attr, name, unit, scale in (('mouth_opening_m', 'mouth opening', 'mm', 1e3),
                                    ('fstart_n', 'initial force', 'N', 1.0),
                                    ('travel_m', 'travel distance', 'mm', 1e3)):
        x = np.array([getattr(cd.condition, attr) for cd in data])
        ok = np.isfinite(mean_z)
        if np.ptp(x[ok]) == 0 or ok.sum() < 3:
            continue
        r = np.corrcoef(x[ok], np.abs(mean_z[ok]))[0, 1]
        if abs(r) >= 0.5:
            trends.append(f'{"grows" if r > 0 else "shrinks"} with {name}')
    if trends:
        text += '; ' + ', '.join(trends)
    return text


def window_rms(data, prediction, loc: Location) -> tuple[float, float]:
    """RMS of the residual and of the noise floor in the located window, pooled."""
    res, floor = [], []
    for cd, pr in zip(data, prediction):
        m = (cd.t_s >= loc.t_start_s) & (cd.t_s <= loc.t_end_s)
        if not m.any():
            continue
        res.append((cd.mean(loc.signal) - pr[loc.signal])[m])
        floor.append(noise_scale(cd, loc.signal)[m])
    res, floor = np.concatenate(res), np.concatenate(floor)
    return float(np.sqrt(np.mean(res ** 2))), float(np.sqrt(np.mean(floor ** 2)))


def overall_rms(data, prediction, signal='force_n') -> tuple[float, float]:
    res = np.concatenate([cd.mean(signal) - pr[signal] for cd, pr in zip(data, prediction)])
    floor = np.concatenate([noise_scale(cd, signal) for cd in data])
    return float(np.sqrt(np.mean(res ** 2))), float(np.sqrt(np.mean(floor ** 2)))
