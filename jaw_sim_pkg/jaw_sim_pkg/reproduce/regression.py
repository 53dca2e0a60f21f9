"""
Claims regression: the committed list of the claims each parameter set meets.

``data/claims_met.json`` holds, per parameter set, the ids of the claims met and every claim's
model value when the list was written.  ``changes()`` recomputes them and names each claim
that stopped or started passing; ``tests/test_claims_regression.py`` fails on any, so a
change of the physics, a parameter or a claim that moves a verdict must update the list in
the same commit:

    python -m jaw_sim_pkg.reproduce.regression --update
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

import numpy as np

from ..model.parameters import PARAMETER_SETS, set_values
from .report import all_claims

MET_FILE = pathlib.Path(__file__).with_name('data') / 'claims_met.json'


def current() -> dict:
    """Set -> {'met': [ids], 'values': {id: model value or None}} computed now."""
    out = {}
    for s in PARAMETER_SETS:
        claims, _ = all_claims(set_values(s), with_sensitivity=True)
        out[s] = {'met': [c.id for c in claims if c.passed],
                  'values': {c.id: (round(float(c.model), 6) if np.isfinite(c.model) else None)
                             for c in claims}}
    return out


def changes(committed: dict, now: dict) -> list:
    """One sentence per claim whose verdict differs between ``committed`` and ``now``."""
    msgs = []
    for s in PARAMETER_SETS:
        old, new = committed.get(s, {'met': [], 'values': {}}), now[s]
        old_met, new_met = set(old['met']), set(new['met'])
        for cid in sorted(set(old['values']) | set(new['values'])):
            was, is_ = cid in old_met, cid in new_met
            if was == is_:
                continue
            msgs.append(f'{s}: claim {cid} {"stopped" if was else "started"} passing '
                        f'(model value {old["values"].get(cid)} -> {new["values"].get(cid)}); '
                        'update reproduce/data/claims_met.json with `python -m '
                        'jaw_sim_pkg.reproduce.regression --update` in the same change')
    return msgs


def main(argv=None) -> int:
    """Check (default) or rewrite the committed list."""
    ap = argparse.ArgumentParser(
        prog='python -m jaw_sim_pkg.reproduce.regression',
        description='Compare the claims each parameter set meets with the committed list '
                    '(reproduce/data/claims_met.json), or rewrite it.')
    ap.add_argument('--update', action='store_true',
                    help='write the list as computed now instead of checking it')
    a = ap.parse_args(argv)
    now = current()
    if a.update:
        MET_FILE.write_text(json.dumps(now, indent=1, sort_keys=True) + '\n')
        for s in PARAMETER_SETS:
            print(f'{s}: {len(now[s]["met"])} of {len(now[s]["values"])} claims met')
        print(f'written to {MET_FILE}')
        return 0
    msgs = changes(json.loads(MET_FILE.read_text()), now)
    for m in msgs:
        print(m)
    print('claims regression: ' + ('no change' if not msgs else f'{len(msgs)} change(s)'))
    return 1 if msgs else 0


if __name__ == '__main__':
    sys.exit(main())
