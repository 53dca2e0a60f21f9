"""
The finder's figures: the overlay of recordings and refits, and the residual map.

Both speak in the units a reader checks against the paper (N, mm, m/s, ms after the release)
and in noise floors (the standard error of a condition mean, ``refit.noise_scale``), the
unit in which the finder itself decides.  The residual drawn is the one ``locate`` uses:
recording mean minus model, over the noise floor, averaged over 1 ms.
"""

from __future__ import annotations

import pathlib
import warnings

import numpy as np

from . import locate as loc_mod
from .dataset import POST_IMPACT_S, SIGNAL_WORDS
from .explain import calibration_view, located_in_calibration
from .refit import noise_scale

# signal -> (unit shown, factor from SI)
UNITS = {'force_n': ('N', 1.0), 'position_m': ('mm', 1e3), 'velocity_m_s': ('m/s', 1.0)}
MAX_PANELS = 4
DATA_STYLE = dict(color='k', lw=1.0)
BASELINE_STYLE = dict(color='C3', lw=1.6)
AFTER_STYLE = dict(color='C0', lw=1.6, ls=(0, (5, 2)))
WINDOW_STYLE = dict(color='C1', alpha=0.18, lw=0)


def _plt():
    # local: matplotlib is heavy and only the figures need it (the finder runs without)
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def after_fit(d):
    """Return (label, FitResult) of the 'after' refit: the named one, else the best tried."""
    if d.chosen is not None:
        names = ' + '.join(c.mechanism.name for c in d.accepted) or d.chosen.mechanism.name
        return f'+ {names}', d.final if d.final is not None else d.chosen.fit
    refitted = [c for c in d.candidates if c.fit is not None]
    if refitted:
        best = max(refitted, key=lambda c: c.delta_bic)
        return f'+ {best.mechanism.name} (best candidate, not named)', best.fit
    return None, None


def label_of(cd) -> str:
    """Return a condition's label, a calibration trial's marked as such."""
    return cd.condition.label if cd.fixture is None else f'calibration {cd.condition.label}'


def signal_of(d) -> str:
    """Return the signal the figures show: the located one, else the force."""
    return d.location.signal if d.location is not None else 'force_n'


def smoothed_z(cd, pred, signal: str) -> np.ndarray:
    """Return the residual over the noise floor, 1 ms running mean (as ``locate.z_maps``)."""
    r = (cd.mean(signal) - pred.signal(signal)) / noise_scale(cd, signal)
    k = max(1, int(round(loc_mod.SMOOTH_S / (cd.t_s[1] - cd.t_s[0]))))
    return np.convolve(r, np.ones(k) / k, mode='same')


def panel_conditions(d) -> list:
    """
    Return up to MAX_PANELS condition indices to draw, worst first.

    With a located window: its worst conditions whose recording covers the whole window,
    then those that cover part of it; a condition whose data end before the window starts is
    not drawn (its panel would show nothing of the misfit).  Without one: the conditions with
    the largest mean |residual| / noise floor.
    """
    loc = d.location
    pred = d.baseline.prediction
    signal = signal_of(d)
    t0, t1 = (loc.t_start_s, loc.t_end_s) if loc is not None else (-np.inf, np.inf)

    def badness(i):
        cd = d.data[i]
        m = (cd.t_s >= t0) & (cd.t_s <= t1)
        return -np.abs(smoothed_z(cd, pred[i], signal)[m]).mean() if m.any() else 0.0

    if loc is None:
        return sorted(range(len(d.data)), key=badness)[:MAX_PANELS]
    by_label = {cd.condition.label: i for i, cd in enumerate(d.data)}
    ranked = [by_label[x] for x in loc.conditions if x in by_label]
    ranked += sorted((i for i in range(len(d.data)) if i not in ranked), key=badness)
    full = [i for i in ranked if d.data[i].t_s[-1] >= loc.t_end_s]
    part = [i for i in ranked if loc.t_start_s <= d.data[i].t_s[-1] < loc.t_end_s]
    return (full + part)[:MAX_PANELS]


def overlay(d, path: pathlib.Path) -> pathlib.Path:
    """
    Draw the recordings against the refits, three rows per condition.

    Row 1 the whole trial, row 2 a zoom on the located window (where a misfit of 1 N is
    visible), row 3 the residual of both refits in noise floors over the zoom.
    """
    plt = _plt()
    signal = signal_of(d)
    unit, k = UNITS[signal]
    word = SIGNAL_WORDS[signal]
    label_after, after = after_fit(d)
    loc = d.location
    show = panel_conditions(d)
    fig, axs = plt.subplots(3, len(show), figsize=(4.0 * len(show) + 0.6, 8.2),
                            squeeze=False, gridspec_kw={'height_ratios': [2, 3, 2]})
    for col, i in enumerate(show):
        cd = d.data[i]
        t = cd.t_s * 1e3
        mean, se = cd.mean(signal) * k, noise_scale(cd, signal) * k
        fits = [(d.baseline.prediction[i].signal(signal) * k, BASELINE_STYLE)]
        if after is not None:
            fits.append((after.prediction[i].signal(signal) * k, AFTER_STYLE))
        top, zoom, res = axs[0][col], axs[1][col], axs[2][col]
        for ax in (top, zoom):
            ax.fill_between(t, mean - se, mean + se, color='0.8', lw=0)
            ax.plot(t, mean, **DATA_STYLE)
            for y, style in fits:
                ax.plot(t, y, **style)
        res.axhspan(-1, 1, color='0.9', lw=0)
        for level in (loc_mod.Z_THRESHOLD, -loc_mod.Z_THRESHOLD):
            res.axhline(level, color='0.5', lw=0.8, ls='--')
        res.axhline(0, color='0.3', lw=0.6)
        res.plot(t, smoothed_z(cd, d.baseline.prediction[i], signal), **BASELINE_STYLE)
        if after is not None:
            res.plot(t, smoothed_z(cd, after.prediction[i], signal), **AFTER_STYLE)
        lo, hi = _zoom_range(cd, loc)
        for ax in (top, zoom, res):
            if loc is not None:
                ax.axvspan(loc.t_start_s * 1e3, loc.t_end_s * 1e3, **WINDOW_STYLE)
            ax.axvline(cd.impact_s * 1e3, color='0.4', lw=0.8, ls=':')
            if loc is not None and cd.t_s[-1] < loc.t_end_s:
                ax.axvline(t[-1], color='C2', lw=1.2)
        for ax in (zoom, res):
            ax.set_xlim(lo * 1e3, hi * 1e3)
        # y scaled to the window itself: the impact's spike may leave the zoom, the misfit not
        w0, w1 = ((loc.t_start_s, loc.t_end_s) if loc is not None else (lo, hi))
        _fit_y(zoom, t, [mean - se, mean + se] + [y for y, _ in fits], w0 * 1e3, w1 * 1e3,
               margin=0.25)
        _fit_y(res, t, [smoothed_z(cd, d.baseline.prediction[i], signal)]
               + ([smoothed_z(cd, after.prediction[i], signal)] if after else []),
               lo * 1e3, hi * 1e3, at_least=(-4, 4))
        top.set_title(label_of(cd), fontsize=11)
        top.set_ylabel(f'{word} [{unit}]')
        zoom.set_ylabel(f'{word} [{unit}], zoom')
        res.set_ylabel('residual / noise floor')
        res.set_xlabel('time after release [ms]')
    handles = _legend(d, show, label_after, after is not None)
    fig.legend(handles=handles, loc='upper center', ncol=4, fontsize=9, frameon=False)
    fig.tight_layout(rect=(0, 0, 1, 0.92))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _legend(d, show, label_after, with_after: bool) -> list:
    """Return the overlay's legend handles: data, refits, window, impact, thresholds."""
    from matplotlib.lines import Line2D     # local: heavy, figures only (see _plt)
    from matplotlib.patches import Patch
    loc = d.location
    handles = [Patch(color='0.8', label='recordings: mean +- noise floor (SE)'),
               Line2D([], [], **DATA_STYLE, label='recordings: mean'),
               Line2D([], [], **BASELINE_STYLE, label='baseline refit (paper\'s model)')]
    if with_after:
        handles.append(Line2D([], [], **AFTER_STYLE, label=f'refit {label_after}'))
    if loc is not None:
        handles.append(Patch(**WINDOW_STYLE, label=f'located window '
                             f'{loc.t_start_s * 1e3:.2f}-{loc.t_end_s * 1e3:.2f} ms'))
    handles.append(Line2D([], [], color='0.4', lw=0.8, ls=':', label='impact (end stop)'))
    if loc is not None and any(d.data[i].t_s[-1] < loc.t_end_s for i in show):
        handles.append(Line2D([], [], color='C2', lw=1.2, label='recording ends (impact + '
                              f'{POST_IMPACT_S * 1e3:g} ms)'))
    handles.append(Line2D([], [], color='0.5', lw=0.8, ls='--',
                          label=f'+-{loc_mod.Z_THRESHOLD:g} noise floors (locator threshold)'))
    return handles


def _zoom_range(cd, loc) -> tuple:
    """Return the zoom's time range [s]: the window and as much again each side (>= 2 ms)."""
    if loc is None:
        return cd.t_s[0], cd.t_s[-1]
    pad = max(loc.t_end_s - loc.t_start_s, 2e-3)
    return max(cd.t_s[0], loc.t_start_s - pad), min(cd.t_s[-1] + 2e-4, loc.t_end_s + pad)


def _fit_y(ax, t, curves, lo, hi, at_least=None, margin=0.05) -> None:
    """Scale the y axis to the curves inside [lo, hi] (ms), with a margin (fraction)."""
    m = (t >= lo) & (t <= hi)
    if not m.any():
        return
    vals = np.concatenate([c[m] for c in curves])
    vals = vals[np.isfinite(vals)]
    if vals.size == 0:
        return
    a, b = float(vals.min()), float(vals.max())
    if at_least is not None:
        a, b = min(a, at_least[0]), max(b, at_least[1])
    pad = margin * (b - a or 1.0)
    ax.set_ylim(a - pad, b + pad)


def residual_map(d, path: pathlib.Path) -> tuple:
    """
    Draw the smoothed residual / noise floor over time x condition; return (path, stats).

    Grey is "no data" (a condition's recording ends at its impact + 3 ms), not zero.  The
    colour scale is linear within +-3 noise floors (the locator's threshold) and logarithmic
    beyond, so large residuals keep their size instead of saturating.  Black ticks mark each
    condition's impact; the located window is outlined on its worst conditions.
    """
    plt = _plt()
    from matplotlib.colors import SymLogNorm   # local: heavy, figures only (see _plt)
    from matplotlib.patches import Rectangle
    signal = signal_of(d)
    label_after, after = after_fit(d)
    panels = [('baseline refit', d.baseline.prediction)]
    if after is not None:
        panels.append((label_after, after.prediction))
    maps = []
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', RuntimeWarning)
        for _, pred in panels:
            maps.append(loc_mod.z_maps(d.data, pred)[signal])
        finite = np.concatenate([np.abs(z[np.isfinite(z)]) for _, z in maps])
    vmax = max(6.0, float(np.ceil(np.percentile(finite, 99.5)))) if finite.size else 6.0
    norm = SymLogNorm(linthresh=loc_mod.Z_THRESHOLD, linscale=1.0, vmin=-vmax, vmax=vmax)
    n = len(d.data)
    labels = [label_of(cd) for cd in d.data]
    worst = set(d.location.conditions) if d.location is not None else set()
    fig, axs = plt.subplots(1, len(panels), figsize=(6.5 * len(panels), max(4.0, 0.34 * n + 2)),
                            squeeze=False)
    import matplotlib   # local: heavy, figures only (see _plt)
    cmap = matplotlib.colormaps['RdBu_r'].with_extremes(bad='0.72')    # grey: no data
    for ax, (title, _), (grid, z) in zip(axs[0], panels, maps):
        im = ax.imshow(np.ma.masked_invalid(z), aspect='auto', cmap=cmap, norm=norm,
                       interpolation='nearest',
                       extent=[grid[0] * 1e3, grid[-1] * 1e3, n - 0.5, -0.5])
        ax.plot([cd.impact_s * 1e3 for cd in d.data], range(n), '|', color='k', ms=9, mew=1.5)
        if d.location is not None:
            t0, t1 = d.location.t_start_s * 1e3, d.location.t_end_s * 1e3
            for row, cd in enumerate(d.data):
                if cd.condition.label in worst:
                    ax.add_patch(Rectangle((t0, row - 0.5), t1 - t0, 1.0, fill=False,
                                           ec='k', lw=1.4))
            ax.axvline(t0, color='k', lw=0.6, ls='--')
            ax.axvline(t1, color='k', lw=0.6, ls='--')
        ax.set_yticks(range(n), labels, fontsize=9)
        for tick, cd in zip(ax.get_yticklabels(), d.data):
            if cd.condition.label in worst:
                tick.set_fontweight('bold')
        ax.set_title(f'{SIGNAL_WORDS[signal]} residual / noise floor: {title}', fontsize=11)
        ax.set_xlabel('time after release [ms]', fontsize=10)
        ax.tick_params(axis='x', labelsize=9)
        bar = fig.colorbar(im, ax=ax)
        ticks = sorted({0.0, 1.0, loc_mod.Z_THRESHOLD, 2 * loc_mod.Z_THRESHOLD, vmax})
        ticks = [-x for x in reversed(ticks) if x] + ticks
        bar.set_ticks(ticks, labels=[f'{x:g}' for x in ticks])
        bar.set_label(f'noise floors (linear within +-{loc_mod.Z_THRESHOLD:g}, log beyond)',
                      fontsize=9)
        bar.ax.tick_params(labelsize=8)
    fig.text(0.01, 0.005, 'grey: no data (after the recording ends); |: impact; outlined: '
             'located window on its worst conditions (bold)', fontsize=9)
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path, _post_impact(d, panels, maps)


def _post_impact(d, panels, maps) -> dict:
    """Return the largest |residual| / floor before and after the impacts, per panel."""
    out = {}
    for (title, _), (grid, z) in zip(panels, maps):
        before, after, beyond = 0.0, 0.0, 0
        for row, cd in enumerate(d.data):
            zr = np.abs(z[row])
            pre = np.isfinite(zr) & (grid < cd.impact_s)
            post = np.isfinite(zr) & (grid >= cd.impact_s)
            if pre.any():
                before = max(before, float(zr[pre].max()))
            if post.any():
                after = max(after, float(zr[post].max()))
                beyond += bool(zr[post].max() > loc_mod.Z_THRESHOLD)
        out[title] = {'max_before_impact': before, 'max_after_impact': after,
                      'conditions_beyond_after_impact': beyond}
    return out


def post_impact_note(d, stats: dict) -> str:
    """Return one paragraph on the residuals after the impact (``residual_map``'s stats)."""
    if not stats:
        return ''
    parts = [f'{v["max_after_impact"]:.0f} in the {title} ({v["conditions_beyond_after_impact"]}'
             f' of {len(d.data)} conditions beyond {loc_mod.Z_THRESHOLD:g})'
             for title, v in stats.items()]
    big = any(v['max_after_impact'] > loc_mod.Z_THRESHOLD for v in stats.values())
    if not big:
        return (f'After the impact the residual stays within {loc_mod.Z_THRESHOLD:g} noise '
                f'floors ({"; ".join(parts)}).')
    return ('After the impact (| in the residual map) the residual reaches '
            + '; '.join(parts) + ' noise floors.  The end stop turns the bar around within '
            'about a millisecond: there the force changes by tens of newtons per 0.1 ms, so '
            'an impact a fraction of a millisecond earlier or later than modelled, or an end '
            'stop unlike the device model\'s, gives a large residual.  Each condition keeps '
            f'only {POST_IMPACT_S * 1e3:g} ms after its impact, so these samples weigh little '
            'in the refits; read them as a statement about the impact, not about the '
            'unloading.')


def write_all(d, out_dir: pathlib.Path) -> tuple:
    """
    Write overlay.png and residual_map.png into ``out_dir``; return (paths, notes).

    A misfit located in the calibration trials is drawn on them (``explain.calibration_view``).
    """
    if located_in_calibration(d):
        d = calibration_view(d)
    out_dir.mkdir(parents=True, exist_ok=True)
    p1 = overlay(d, out_dir / 'overlay.png')
    p2, stats = residual_map(d, out_dir / 'residual_map.png')
    return [p1, p2], {'residual_map.png': post_impact_note(d, stats)}
