"""Assemble the reproduction table (claims + sensitivity) as markdown and JSON objects."""

from __future__ import annotations

import numpy as np

from ..model.parameters import defaults
from . import claims as claims_mod
from .sensitivity import DOMINANT, sensitivities


def sensitivity_claims(sens: dict) -> list:
    dom = [v for n, v in sens.items() if n in DOMINANT]
    other = [v for n, v in sens.items() if n not in DOMINANT]
    c = claims_mod.Claim
    top_other = max((n for n in sens if n not in DOMINANT), key=lambda n: sens[n])
    return [
        c('R15a', 'sensitivity: % change of Foutput per +1 % of the dominant parameters '
          f'({", ".join(DOMINANT)}), range (paper 0.1-0.9 %)', 0.5,
          0.5 * (min(dom) + max(dom)), '%', 0.09,
          f'model range {min(dom):.3f}-{max(dom):.3f} %; both ends within 0.09 (10 % of 0.9)',
          ((0.1, min(dom)), (0.9, max(dom)))),
        c('R15b', 'sensitivity: largest % change of Foutput per +1 % of any other parameter '
          '(paper 0.0-0.07 %)', 0.07, max(other), '%', 0.007,
          f'largest: {top_other} ({sens[top_other]:.3f} %)'),
    ]


def all_claims(params=None, with_sensitivity=True):
    p = defaults() if params is None else np.asarray(params)
    out = claims_mod.compute(p)
    sens = None
    if with_sensitivity:
        sens = sensitivities(p)
        out += sensitivity_claims(sens)
    order = {f'R{i}': i for i in range(1, 17)}
    out.sort(key=lambda c: (order[c.id.rstrip('abcdef')], c.id))
    return out, sens


def markdown(claims, sens=None) -> str:
    lines = ['| id | claim | paper | model | unit | tolerance | pass | note |',
             '|---|---|---|---|---|---|---|---|']
    for c in claims:
        m = 'nan' if not np.isfinite(c.model) else f'{c.model:.4g}'
        lines.append(f'| {c.id} | {c.claim} | {c.paper:g} | {m} | {c.unit} | +-{c.tolerance:.3g} '
                     f'| {"yes" if c.passed else "**no**"} | {c.note} |')
    n_ok = sum(c.passed for c in claims)
    lines.append('')
    lines.append(f'{n_ok} of {len(claims)} claims met.')
    if sens:
        lines += ['', '### Sensitivity (+1 % on each parameter, % change of mean Foutput over '
                  'the movement)', '',
                  '| parameter | % change |', '|---|---|']
        for n, v in sorted(sens.items(), key=lambda kv: -kv[1]):
            lines.append(f'| {n} | {v:.4f} |')
    return '\n'.join(lines)
