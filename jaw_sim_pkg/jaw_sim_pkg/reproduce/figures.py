"""Figures mirroring the paper's Fig. 4B, 7, 8 and 9 (PNG), drawn from simulations."""

from __future__ import annotations

import pathlib

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..model import fibre, simulate, simulate_batch  # noqa: E402
from ..model.parameters import INDEX, defaults  # noqa: E402
from .claims import (FREE_FORCES, FREE_TITLES, FREE_TRAVELS_MM, FREE_VARIANTS, REF,  # noqa: E402
                     free_jaw_impact_velocities, simulate_claims, suspension_period_s)


def draw_all(out: pathlib.Path, p, draws=None):
    """Draw Fig. 4B, 7, 8 and 9 into ``out`` (bands over ``draws``, parameter vectors)."""
    fig4b(out / 'fig4b.png', p)
    fig7(out / 'fig7.png', p, draws)
    fig8(out / 'fig8.png', p)
    bands = None
    if draws is not None and len(draws):
        bands = [free_jaw_impact_velocities(d, simulate_claims(d)) for d in draws]
    fig9(out / 'fig9.png', free_jaw_impact_velocities(p), bands)


def fig4b(out: pathlib.Path, p=None):
    """Fresistance and its components after unloading, 100 N / TD 3.7 mm."""
    tr = simulate(REF, p, after_impact_s=0.003)
    m = tr.t >= -0.001
    t = tr.t[m] * 1e3
    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(7, 6.5), sharex=True,
                                  gridspec_kw={'height_ratios': (1.3, 1)})
    ax.plot(t, tr['f_resistance_n'][m], 'k', lw=2.5, label='Fresistance')
    for ch, lab in (('f_offset_n', 'Foffset'), ('f_magnet_n', 'Fmagnet'),
                    ('f_vibration_n', 'Fvibration'), ('f_end_n', 'Fend')):
        ax.plot(t, tr[ch][m], lw=1, label=lab)
        ax2.plot(t, tr[ch][m], lw=1.2, label=lab)
    ax.set(ylabel='force [N]', title='Fig. 4B: device resistance, 100 N, TD 3.7 mm',
           ylim=(-5, 110))
    ax.legend(fontsize=8)
    ax.text(0.98, 0.5, f'Fend peaks at {np.max(tr["f_end_n"]):.0f} N at the end stop '
            '(off scale)', transform=ax.transAxes, ha='right', fontsize=8)
    small = np.concatenate([tr[c][m] for c in ('f_offset_n', 'f_vibration_n')])
    lim = max(10.0, 1.5 * float(np.max(np.abs(small))))
    ax2.set(xlabel='time from unloading [ms]', ylabel='force [N]', ylim=(-lim, lim),
            title=f'the components at +-{lim:.0f} N (Fend and Fmagnet clipped)')
    ax2.axhline(0, color='0.8', lw=0.8)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def _band(ax, t_ms, draws, channel, t_keep):
    """Shade the 5-95 % band of ``channel`` over the posterior draws (times ``t_keep`` [s])."""
    trials = simulate_batch([REF] * len(draws), np.asarray(draws), after_impact_s=0.0,
                            t_max_s=0.05)
    ys = np.array([np.interp(t_keep, tr.t, tr[channel], right=np.nan) for tr in trials])
    lo, hi = np.nanpercentile(ys, 5, axis=0), np.nanpercentile(ys, 95, axis=0)
    ax.fill_between(t_ms, lo, hi, color='0.6', alpha=0.4, lw=0, label='5-95 % band')


def fig7(out: pathlib.Path, p=None, draws=None):
    """Draw the internal mechanics of closers and openers, 100 N / MO 33.5 / TD 3.7."""
    tr = simulate(REF, p, after_impact_s=0.0)
    m = tr.t >= -0.002
    t = tr.t[m] * 1e3
    i0 = int(np.argmin(np.abs(tr.t[m])))
    fig, axs = plt.subplots(3, 2, figsize=(10, 9), sharex=True)
    for col, mus in enumerate(('closer', 'opener')):
        ax = axs[0, col]
        ax.plot(t, tr[f'{mus}_active_force_n'][m], label='Factive')
        ax.plot(t, tr[f'{mus}_passive_force_n'][m], label='Fpassive')
        ax.plot(t, tr[f'{mus}_tendon_force_n'][m], label=f'F{mus}s')
        if mus == 'closer':
            if draws is not None and len(draws):
                _band(ax, t, draws, 'f_output_n', tr.t[m])
            ax.plot(t, tr['f_output_n'][m], 'k', label='Foutput')
            f_hz = 1.0 / suspension_period_s(defaults() if p is None else p)
            ax.text(0.02, 0.03, f'Foutput rings at the mandible/bar mode through the tooth '
                    f'suspension ({f_hz:.0f} Hz, undamped)', transform=ax.transAxes, fontsize=7)
        ax.set(ylabel='force [N]', title=f'{mus}s')
        ax.legend(fontsize=8)
        mtu = -tr['mandible_position_m'][m] if mus == 'closer' else tr['mandible_position_m'][m]
        lf = tr[f'{mus}_fibre_length_m'][m]
        lt = tr[f'{mus}_tendon_length_m'][m]
        ax = axs[1, col]
        ax.plot(t, (mtu - mtu[i0]) * 1e3, label='muscle')
        ax.plot(t, (lf - lf[i0]) * 1e3, label='fibres')
        ax.plot(t, (lt - lt[i0]) * 1e3, label='tendinous sheet')
        ax.set(ylabel='length change [mm]')
        ax.legend(fontsize=8)
        ax = axs[2, col]
        vm = -tr['mandible_velocity_m_s'][m] if mus == 'closer' else tr['mandible_velocity_m_s'][m]
        ax.plot(t, vm, label='muscle')
        ax.plot(t, tr[f'{mus}_fibre_velocity_m_s'][m], label='fibres')
        ax.plot(t, tr[f'{mus}_tendon_velocity_m_s'][m], label='tendinous sheet')
        ax.set(ylabel='velocity [m/s]', xlabel='time from unloading [ms]')
        ax.legend(fontsize=8)
    fig.suptitle('Fig. 7: internal mechanics, 100 N, MO 33.5 mm, TD 3.7 mm')
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def fig8(out: pathlib.Path, p=None):
    """Force-length and force-velocity curves with the range covered in the reference trial."""
    p = defaults() if p is None else p
    tr = simulate(REF, p, after_impact_s=0.0)
    m = tr.t >= 0
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.5))
    ln = np.linspace(0.4, 1.6, 300)
    fl = [fibre.active_force_length(x, p[INDEX['fl_a']], p[INDEX['fl_b']], p[INDEX['fl_s']])
          for x in ln]
    pe = [fibre.passive_force(x, p[INDEX['passive_slack_length']],
                              p[INDEX['passive_stiffness']], p[INDEX['passive_scale']])
          for x in ln]
    a1.plot(ln, fl, 'k', label='active (Otten)')
    a1.plot(ln, pe, 'k--', label='passive')
    for mus, c in (('closer', 'C0'), ('opener', 'C3')):
        lopt = p[INDEX[f'{mus}_optimal_fibre_length']]
        x = tr[f'{mus}_fibre_length_m'][m] / lopt
        fmax = p[INDEX[f'{mus}_fmax']]
        r = tr.recruitment[0 if mus == 'closer' else 1]
        y = tr[f'{mus}_isometric_active_force_n'][m] / (fmax * r)
        a1.plot(x, y, c, lw=3, label=f'{mus}s during the trial')
        a1.plot(x[0], y[0], 'o', color=c)
        a1.plot(x[-1], y[-1], 'o', mfc='w', color=c)
    a1.set(xlabel='normalized fibre length', ylabel='normalized force', title='A: force-length')
    a1.legend(fontsize=8)
    for mus, c in (('closer', 'C0'), ('opener', 'C3')):
        v = tr[f'{mus}_fibre_velocity_m_s'][m]
        f = tr[f'{mus}_active_force_n'][m]
        a2.plot(v, f, c, lw=2, label=f'{mus}s')
        a2.plot(v[0], f[0], 'o', color=c)
        a2.plot(v[-1], f[-1], 'o', mfc='w', color=c)
    a2.axvline(0, color='0.7')
    a2.set(xlabel='fibre velocity (lengthening +) [m/s]', ylabel='active force [N]',
           title='B: force-velocity during the trial')
    a2.legend(fontsize=8)
    for ax in (a1, a2):
        ax.plot([], [], 'ko', label='start (release)')
        ax.plot([], [], 'ko', mfc='w', label='end (impact)')
        ax.legend(fontsize=8)
    fig.suptitle('Fig. 8: 100 N, MO 33.5 mm, TD 3.7 mm; black symbols: start, white: end')
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def fig9(out: pathlib.Path, velocities: dict, bands=None):
    """
    Draw the free-jaw impact velocities (A) and the ablations (B-E), with bands if given.

    ``velocities``: (variant, Fstart) -> (velocities at 2, 4, 6, 8 mm, ``claims.free_end``).
    A missing bar is a travel the jaw never reaches: it stops first, or is still closing after
    300 ms (the panel says which, and where).
    """
    fig, axs = plt.subplots(1, len(FREE_VARIANTS), figsize=(17, 4.2), sharey=False)
    w = 0.25
    x = np.arange(len(FREE_TRAVELS_MM))
    for ax, (name, letter) in zip(axs, zip(FREE_VARIANTS, 'ABCDE')):
        stops = []
        for j, f in enumerate(FREE_FORCES):
            v, (far, how) = velocities[(name, f)]
            err = None
            if bands:
                b = np.array([bd[(name, f)][0] for bd in bands], dtype=float)
                lo, hi = np.nanpercentile(b, 5, axis=0), np.nanpercentile(b, 95, axis=0)
                err = np.vstack([np.clip(np.asarray(v) - lo, 0, None),
                                 np.clip(hi - np.asarray(v), 0, None)])
            ax.bar(x + (j - 1) * w, v, w, yerr=err, capsize=2, label=f'{f:g} N')
            if how == 'stopped':
                stops.append(f'{f:g} N stops at {far * 1e3:.1f} mm')
            elif how == 'moving':
                stops.append(f'{f:g} N: {far * 1e3:.1f} mm at 300 ms, still closing')
        ax.set_xticks(x, [f'{td:g}' for td in FREE_TRAVELS_MM])
        ax.set(title=f'{letter}: {FREE_TITLES[name]}', xlabel='travel [mm]')
        ax.text(0.02, 0.98, '\n'.join(stops) or 'every run reaches 8.5 mm',
                transform=ax.transAxes, va='top', fontsize=7)
    axs[0].set_ylabel('impact velocity [m/s]')
    axs[0].legend(fontsize=8, loc='lower right')
    fig.suptitle('Fig. 9: free jaw, MO 33.5 mm (each run until the travel is reached or the '
                 'jaw stops, at most 300 ms); error bars: 5-95 % over the posterior draws')
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
