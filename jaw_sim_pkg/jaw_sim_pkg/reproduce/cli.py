"""
`reproduce`: compute the reproduction table of Slager et al. (1997) and draw its figures.

Every number is computed from simulations when it runs.  The table has one column per
parameter set (the one of ``--parameters`` first, with its prediction band from the committed
posterior, then the other set for comparison), the group of each claim (``fit``: the
reconstruction of the ``paper`` set may use it; ``held_out``: it may not), the paper's stated
inputs, the sensitivities and the parameter table.  The last line printed is the held-out
pass rate of the leading set.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

import numpy as np

from ..fitting import posterior
from ..model.parameters import PARAMETER_SETS, parameter_set, set_values, table_markdown
from . import claims as claims_mod
from .report import all_claims, inputs_markdown, markdown, pass_counts

FIGURES = ('fig4b', 'fig7', 'fig8', 'fig9')


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog='reproduce',
        description='Compute every claim of Slager et al. (1997) from simulations for the '
                    'parameter sets, write DIR/reproduction.md (also printed) and the figures '
                    'fig4b/fig7/fig8/fig9.png, and print the held-out pass rate last.')
    ap.add_argument('--parameters', choices=PARAMETER_SETS, default='paper',
                    help='parameter set that leads the table, the figures and the JSON: paper '
                         '(the paper\'s stated values; only what its lost tables held is '
                         'fitted) or reconstructed (the earlier fit of fifteen values); the '
                         'other set is shown beside it; default paper')
    ap.add_argument('--out-dir', default='reports/reproduce', metavar='DIR',
                    help='folder for reproduction.md and the PNGs; default reports/reproduce')
    ap.add_argument('--json', metavar='FILE',
                    help='also write the leading set\'s claims as a JSON list of {id, group, '
                         'claim, paper, model, unit, relation, tolerance, pass, note[, ends, '
                         'interval, band]}')
    ap.add_argument('--no-figures', action='store_true', help='do not draw the PNG figures')
    ap.add_argument('--no-sensitivity', action='store_true',
                    help='skip the sensitivity analysis (and so claims R15a-c)')
    ap.add_argument('--no-bands', action='store_true',
                    help='skip the prediction bands from the posterior draws')
    return ap


def bands(claims, with_sensitivity=False):
    """Set each claim's 5-95 % band over the committed posterior draws of the paper set."""
    doc = posterior.load()
    if doc is None:
        return None
    P = posterior.draw_vectors(doc)
    values = {c.id: [] for c in claims}
    for p in P:
        for c in claims_mod.compute(p):
            values[c.id].append(c.model)
    for c in claims:
        v = np.asarray(values.get(c.id, []), dtype=float)
        v = v[np.isfinite(v)]
        if v.size:
            c.band = (float(np.percentile(v, 5)), float(np.percentile(v, 95)))
    return P


def posterior_markdown() -> str:
    """Return the table of the paper set's posterior intervals (empty without the file)."""
    doc = posterior.load()
    if doc is None:
        return ''
    lines = [f'Posterior of the reconstructed values of `paper` ({doc["method"]}; '
             f'{doc["walkers"]} walkers x {doc["steps"]} steps, {doc["burn_in"]} discarded, '
             f'{doc["evaluations"]} evaluations in {doc["wall_s"]:.0f} s, acceptance '
             f'{doc["acceptance"]:.2f}; a short chain: the intervals are indicative).', '',
             '| parameter | fit | median | 5-95 % | bounds | unit |', '|---|---|---|---|---|---|']
    reg = parameter_set('paper')
    for n, q in doc['quantiles'].items():
        p = reg[n]
        lines.append(f'| {n} | {q["at_fit"]:.4g} | {q["q50"]:.4g} | {q["q05"]:.4g}-'
                     f'{q["q95"]:.4g} | [{p.lower:g}, {p.upper:g}] | {p.unit} |')
    return '\n'.join(lines)


def main(argv=None) -> int:
    """Run the reproduction; return the exit code."""
    a = _parser().parse_args(argv)
    out = pathlib.Path(a.out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        print(f'reproduce: cannot create output folder {out}: {e.strerror}', file=sys.stderr)
        return 2
    order = [a.parameters] + [s for s in PARAMETER_SETS if s != a.parameters]
    vectors = {s: set_values(s) for s in order}
    sets, sens = {}, None
    for s in order:
        sets[s], sn = all_claims(vectors[s], with_sensitivity=not a.no_sensitivity)
        sens = sens if sens is not None else sn
    draws = None
    if a.parameters == 'paper' and not a.no_bands:
        draws = bands(sets['paper'])
    md = ['# Reproduction of Slager et al. (1997)', '',
          f'Leading set: `{a.parameters}`. Group `fit`: claims the reconstruction of the `paper` '
          'set uses (R1-R7, the paper\'s model\'s own Fig. 7 and 8 numbers); `held_out`: '
          'claims no fit of the `paper` set sees (R9, the experiments\' 100 N unloading, among '
          'them; the '
          '`reconstructed` set was fitted to R1-R14, so its R9-R14 are not held out). Band: '
          '5-95 % of the model value over the posterior draws of the `paper` set '
          '(model/data/paper_posterior.json).', '',
          markdown(sets, sens), '', '## Inputs of the model (not claims)', '',
          inputs_markdown(vectors), '', '## Uncertainty', '', posterior_markdown(), '']
    if not a.no_figures:
        from . import figures     # local: matplotlib, only when figures are drawn
        figures.draw_all(out, vectors[a.parameters], draws)
        md += ['## Figures', ''] + [f'![{n}]({n}.png)' for n in FIGURES] + ['']
    md += [f'## Parameters (`{a.parameters}`)', '', table_markdown(parameter_set(a.parameters)),
           '']
    text = '\n'.join(md)
    (out / 'reproduction.md').write_text(text)
    print(text)
    if a.json:
        pathlib.Path(a.json).write_text(json.dumps([c.as_dict() for c in sets[a.parameters]],
                                                   indent=2))
    if not a.no_figures:
        print(f'figures written to {out}/' + ', '.join(f'{n}.png' for n in FIGURES))
    k = pass_counts(sets[a.parameters])
    for g in ('fit', 'all'):
        print(f'{a.parameters}: {g} claims met {k[g][0]} of {k[g][1]}')
    met, n = k['held_out']
    print(f'{a.parameters}: held-out claims met {met} of {n} ({100.0 * met / n:.0f} %)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
