"""
Locate a misfit: which signal, which time window, which conditions, and its signature.

For each condition and signal the residual (recording mean minus model) is expressed in units
of the noise floor and smoothed over 1 ms.  A misfit is where the smoothed residual stays
beyond ``Z_THRESHOLD`` for at least ``MIN_WINDOW_S`` in a quarter of the conditions or more, or
beyond ``Z_SINGLE`` in fewer; the located window is the stretch with the largest excess,
trimmed to its core (where the squared misfit is above a quarter of its peak), with the
conditions where it acts.
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np

from .dataset import SIGNAL_WORDS, SIGNALS, ConditionData, phase_edges
from .refit import noise_scale

Z_THRESHOLD = 3.0
Z_SINGLE = 5.0          # a misfit in fewer than a quarter of the conditions must stand out more
MIN_WINDOW_S = 1.0e-3
SMOOTH_S = 1.0e-3
GRID_S = 2.5e-4


@dataclasses.dataclass
class Location:
    signal: str
    t_start_s: float
    t_end_s: float
    conditions: list            # labels of the conditions where it acts, worst first
    signature: str
    excess: float               # mean |z| in the window over the threshold conditions
    local: bool = False         # True: it acts in only some of the conditions (``conditions``)

    def as_dict(self) -> dict:
        """Return the JSON form (ms at the edge)."""
        return {'signal': SIGNAL_WORDS[self.signal], 't_start_ms': round(self.t_start_s * 1e3, 2),
                't_end_ms': round(self.t_end_s * 1e3, 2), 'conditions': self.conditions,
                'signature': self.signature, 'local': self.local}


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
            r = (cd.mean(s) - pr.signal(s)) / noise_scale(cd, s)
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


def _condition_runs(grid, z, threshold):
    """Per condition, the (start, end) index runs where |z| stays beyond ``threshold``."""
    n_min = int(round(MIN_WINDOW_S / GRID_S))
    out = []
    az = np.nan_to_num(np.abs(z), nan=0.0)
    for i in range(z.shape[0]):
        out.append([(a, b) for a, b in _runs(az[i] > threshold) if b - a >= n_min])
    return out


def _locate(data, prediction):
    """
    Find the worst misfit: per signal, the stretches of each condition beyond the threshold.

    Pooled: where at least a quarter of the conditions are beyond ``Z_THRESHOLD`` at once
    (a misfit of the model's form, shared by conditions).  Local: a stretch of fewer
    conditions counts when it stays beyond ``Z_SINGLE`` (an effect acting in a few conditions
    only is located there, with those conditions, never pooled into a window where it does
    not act).  The score of a window is its mean excess x duration x the share of conditions.
    """
    maps = z_maps(data, prediction)
    best = None
    n_cond = len(data)
    for s, (grid, z) in maps.items():
        az = np.abs(z)
        beyond = np.nan_to_num(az, nan=0.0) > Z_THRESHOLD
        frac = beyond.mean(axis=0)
        for a, b in _runs(frac >= 0.25):
            if (b - a) * GRID_S < MIN_WINDOW_S:
                continue
            # the conditions that carry the misfit: beyond the threshold for a quarter of the
            # window at least (a condition the refit merely bends near it is not one of them)
            share = beyond[:, a:b].mean(axis=1)
            level = np.nan_to_num(np.nanmean(az[:, a:b], axis=1), nan=0.0)
            rows = np.nonzero((share >= 0.25) & (level >= 0.5 * level.max()))[0]
            if rows.size == 0:
                rows = np.nonzero(beyond[:, a:b].any(axis=1))[0]
            excess = float(np.nanmean(np.where(beyond[:, a:b], az[:, a:b], np.nan)))
            score = excess * (b - a) * frac[a:b].mean()
            if best is None or score > best[0]:
                best = (score, s, a, b, excess, rows)
        runs = _condition_runs(grid, z, Z_SINGLE)
        for i, rr in enumerate(runs):
            for a, b in rr:
                # the conditions whose own stretches overlap this one act together
                rows = [j for j, r2 in enumerate(runs) if any(a2 < b and b2 > a for a2, b2 in r2)]
                a_u = min(a2 for j in rows for a2, b2 in runs[j] if a2 < b and b2 > a)
                b_u = max(b2 for j in rows for a2, b2 in runs[j] if a2 < b and b2 > a)
                excess = float(np.nanmean(az[rows, a_u:b_u]))
                score = excess * (b_u - a_u) * len(rows) / n_cond
                if best is None or score > best[0]:
                    best = (score, s, a_u, b_u, excess, np.array(rows))
    if best is None:
        return None
    _, s, a, b, excess, rows = best
    grid, z = maps[s]
    # the stretch's core: where its conditions' squared misfit is above a quarter of its peak
    # (as ``footprint``); a local effect that changes the rest of the trajectory (a contact
    # pulse delays the impact) is located where it acts, not over all it changed after
    core = np.nan_to_num(np.nanmean(z[rows, a:b] ** 2, axis=0), nan=0.0)
    a0, b0 = _run_around_peak(core)
    a, b = a + a0, a + b0
    excess = float(np.nanmean(np.abs(z[rows, a:b])))
    order = rows[np.argsort(-np.nanmean(np.abs(z[rows, a:b]), axis=1))]
    labels = [data[i].condition.label for i in order]
    sig = signature(data, prediction, s, grid[a], grid[b - 1], z[:, a:b])
    return Location(s, float(grid[a]), float(grid[b - 1]), labels, sig, excess,
                    len(rows) < n_cond)


def _run_around_peak(profile: np.ndarray, share: float = 0.25) -> tuple[int, int]:
    """
    Return the (start, end) indices of the run around the peak above ``share`` of it.

    At least ``MIN_WINDOW_S`` long (centred on the peak where the run is shorter).
    """
    peak = int(np.argmax(profile))
    above = profile >= share * profile[peak]
    a = peak
    while a > 0 and above[a - 1]:
        a -= 1
    b = peak + 1
    while b < profile.size and above[b]:
        b += 1
    n_min = int(round(MIN_WINDOW_S / GRID_S))
    if b - a < n_min:                   # at least the locator's shortest window
        a = max(0, min(a, peak - n_min // 2))
        b = min(profile.size, a + n_min)
    return a, b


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
        a, b = _run_around_peak(gain)
        zwin = z0[:, a:b]
        # the conditions that carry the improvement (an effect of a few conditions is local)
        per = np.nansum(z0[:, a:b] ** 2 - za[s][1][:, a:b] ** 2, axis=1)
        acting = np.nonzero(per >= 0.1 * max(float(per.max()), 1e-300))[0]
        acting = acting[np.argsort(-per[acting])]
        labels = [data[i].condition.label for i in acting]
        sig = signature(data, before, s, grid[a], grid[b - 1], zwin)
        excess = float(np.nanmean(np.abs(zwin[acting])))
        return Location(s, float(grid[a]), float(grid[b - 1]), labels, sig, excess,
                        len(acting) < 0.5 * len(data))


def signature(data, prediction, signal, t0, t1, zwin) -> str:
    """Words for the misfit: direction, phase, and how it grows with the condition."""
    mean_z = np.nanmean(zwin, axis=1)
    sign = np.sign(np.nanmean(mean_z))
    word = SIGNAL_WORDS[signal]
    phases = phase_edges(data[0], prediction[0].force_n)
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
        if loc.local and cd.condition.label not in loc.conditions:
            continue            # a local misfit is judged where it acts
        m = (cd.t_s >= loc.t_start_s) & (cd.t_s <= loc.t_end_s)
        if not m.any():
            continue
        res.append((cd.mean(loc.signal) - pr.signal(loc.signal))[m])
        floor.append(noise_scale(cd, loc.signal)[m])
    res, floor = np.concatenate(res), np.concatenate(floor)
    return float(np.sqrt(np.mean(res ** 2))), float(np.sqrt(np.mean(floor ** 2)))


def overall_rms(data, prediction, signal='force_n') -> tuple[float, float]:
    res = np.concatenate([cd.mean(signal) - pr.signal(signal) for cd, pr in zip(data, prediction)])
    floor = np.concatenate([noise_scale(cd, signal) for cd in data])
    return float(np.sqrt(np.mean(res ** 2))), float(np.sqrt(np.mean(floor ** 2)))
