"""Assemble the reproduction table (claims + sensitivity) as markdown and JSON objects."""

from __future__ import annotations

import numpy as np

from ..model.parameters import INDEX, PAPER_TUNED_RESULTS, defaults
from . import claims as claims_mod
from .sensitivity import DOMINANT, sensitivities


def sensitivity_claims(sens: dict) -> list:
    """R15: the paper's dominant parameters rank on top, and the sizes of both groups."""
    c = claims_mod.Claim
    ranked = sorted(sens, key=lambda n: -sens[n])
    top = ranked[:len(DOMINANT)]
    hits = sum(n in DOMINANT for n in top)
    intruders = [n for n in top if n not in DOMINANT]
    dom = [sens[n] for n in DOMINANT if n in sens]
    other = [n for n in sens if n not in DOMINANT]
    top_other = max(other, key=lambda n: sens[n])
    undefined = ('; not reproducible from the text as it stands: the paper does not say how it '
                 'measured the "percent change in force output" (here: of the mean Foutput over '
                 'the movement), and a 1 % change of 12 % type 2 fibres is 0.12 %-points')
    return [
        c('R15a', f'sensitivity ranking: the paper\'s {len(DOMINANT)} dominant parameters '
          f'({", ".join(DOMINANT)}) are the top {len(DOMINANT)} of all', float(len(DOMINANT)),
          float(hits), 'of the top', 1.0,
          f'outside the paper\'s group in the top: {", ".join(intruders) or "none"}; one '
          'place of tolerance: neighbours at the border of the group may swap' + undefined,
          relation='>='),
        c('R15b', 'sensitivity: % change of Foutput per +1 % of the dominant parameters, range '
          '(paper 0.1-0.9 %)', 0.5, 0.5 * (min(dom) + max(dom)), '%', 0.09,
          f'model {min(dom):.3f}-{max(dom):.3f} %; each end within its stated tolerance'
          + undefined,
          ((0.1, min(dom), claims_mod.stated(0.1, 1)),
           (0.9, max(dom), claims_mod.stated(0.9, 1)))),
        c('R15c', 'sensitivity: largest % change of Foutput per +1 % of any other parameter '
          '(paper 0.0-0.07 %)', 0.07, sens[top_other], '%', claims_mod.stated(0.07, 2),
          f'largest: {top_other}' + undefined, relation='<='),
    ]


def _order(claim) -> tuple:
    base = claim.id.rstrip('abcdef')
    return (int(base[1:]), claim.id)


def all_claims(params=None, with_sensitivity=True):
    """Return (claims sorted by id, sensitivities or None) for one parameter vector."""
    p = defaults() if params is None else np.asarray(params)
    out = claims_mod.compute(p)
    sens = None
    if with_sensitivity:
        sens = sensitivities(p)
        out += sensitivity_claims(sens)
    out.sort(key=_order)
    return out, sens


def pass_counts(claims) -> dict:
    """Group -> (met, total), with 'all'."""
    res = {}
    for g in ('fit', 'held_out'):
        rows = [c for c in claims if c.group == g]
        res[g] = (sum(c.passed for c in rows), len(rows))
    res['all'] = (sum(c.passed for c in claims), len(claims))
    return res


def _fmt(x) -> str:
    return 'nan' if not np.isfinite(x) else f'{x:.4g}'


def markdown(sets: dict, sens=None) -> str:
    """Markdown of the claims for several parameter sets: {set name: claims} (first leads)."""
    names = list(sets)
    lead = sets[names[0]]
    others = {n: {c.id: c for c in sets[n]} for n in names[1:]}
    head = ['id', 'group', 'claim', 'paper', 'unit', 'tolerance']
    for n in names:
        head += [f'model ({n})'] + (['5-95 % band'] if n == names[0] else []) + [f'pass ({n})']
    head.append('note')
    lines = ['| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
    for c in lead:
        tol = '' if c.relation in ('<=', '>=') and c.tolerance == 0 else f'+-{c.tolerance:.3g}'
        row = [c.id, c.group, c.claim, c.paper_text, c.unit, tol, _fmt(c.model),
               (f'{_fmt(c.band[0])}-{_fmt(c.band[1])}' if c.band else ''),
               'yes' if c.passed else '**no**']
        for n in names[1:]:
            o = others[n].get(c.id)
            row += [_fmt(o.model), 'yes' if o.passed else '**no**'] if o else ['', '']
        row.append(c.note.replace('|', '/'))
        lines.append('| ' + ' | '.join(row) + ' |')
    lines.append('')
    for n in names:
        k = pass_counts(sets[n])
        lines.append(f'- `{n}`: fit {k["fit"][0]} of {k["fit"][1]}, held out {k["held_out"][0]} '
                     f'of {k["held_out"][1]}, all {k["all"][0]} of {k["all"][1]} claims met.')
    if sens:
        lines += ['', f'### Sensitivity (`{names[0]}`: +1 % on each parameter, % change of '
                  'mean Foutput over the movement, 100 N / MO 33.5 / TD 3.7)', '',
                  '| rank | parameter | % change | paper\'s dominant group |', '|---|---|---|---|']
        for i, (n, v) in enumerate(sorted(sens.items(), key=lambda kv: -kv[1])):
            lines.append(f'| {i + 1} | {n} | {v:.4f} | {"yes" if n in DOMINANT else ""} |')
    return '\n'.join(lines)


def inputs_markdown(vectors: dict) -> str:
    """Return the paper's stated inputs (not claims) per set: its tuned results, Fopeners."""
    names = list(vectors)
    lines = ['| input | paper | ' + ' | '.join(names) + ' |', '|---|---|' + '---|' * len(names)]
    rows = [('Fopeners before unloading (was R4a)', 'opener_force')]
    rows += [(f'tuned result {n} (was R16)', n) for n in PAPER_TUNED_RESULTS
             if n != 'opener_force']
    for text, n in rows:
        vals = ' | '.join(f'{vectors[s][INDEX[n]]:.4g}' for s in names)
        lines.append(f'| {text} | {PAPER_TUNED_RESULTS[n]:g} | {vals} |')
    return '\n'.join(lines)
