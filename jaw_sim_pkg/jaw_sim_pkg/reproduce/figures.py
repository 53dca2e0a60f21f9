"""Figures mirroring the paper's Fig. 4B, 7, 8 and 9 (PNG), drawn from simulations."""

from __future__ import annotations

import pathlib

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..model import fibre, simulate  # noqa: E402
from ..model.parameters import INDEX, defaults  # noqa: E402
from .claims import FREE_FORCES, FREE_TRAVELS_MM, FREE_VARIANTS, REF  # noqa: E402


def fig4b(out: pathlib.Path, p=None):
    """Fresistance and its components after unloading, 100 N / TD 3.7 mm."""
    tr = simulate(REF, p)
    t = tr.t * 1e3
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(t, tr['f_resistance_n'], 'k', lw=2.5, label='Fresistance')
    for ch, lab in (('f_offset_n', 'Foffset'), ('f_magnet_n', 'Fmagnet'),
                    ('f_vibration_n', 'Fvibration'), ('f_end_n', 'Fend')):
        ax.plot(t, tr[ch], lw=1, label=lab)
    ax.set(xlabel='time from unloading [ms]', ylabel='force [N]',
           title='Fig. 4B: device resistance, 100 N, TD 3.7 mm')
    ax.legend()
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def fig7(out: pathlib.Path, p=None):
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
            ax.plot(t, tr['f_output_n'][m], 'k', label='Foutput')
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
    fig.suptitle('Fig. 8: 100 N, MO 33.5 mm, TD 3.7 mm')
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def fig9(out: pathlib.Path, velocities: dict):
    """Free-jaw impact velocities (A) and the ablations (B-E)."""
    fig, axs = plt.subplots(1, len(FREE_VARIANTS), figsize=(16, 3.8), sharey=False)
    w = 0.25
    x = np.arange(len(FREE_TRAVELS_MM))
    for ax, (name, letter) in zip(axs, zip(FREE_VARIANTS, 'ABCDE')):
        for j, f in enumerate(FREE_FORCES):
            ax.bar(x + (j - 1) * w, velocities[(name, f)], w, label=f'{f:g} N')
        ax.set_xticks(x, [f'{td:g}' for td in FREE_TRAVELS_MM])
        ax.set(title=f'{letter}: {name.replace("_", " ")}', xlabel='travel [mm]')
    axs[0].set_ylabel('impact velocity [m/s]')
    axs[0].legend(fontsize=8)
    fig.suptitle('Fig. 9: free jaw, MO 33.5 mm')
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
