"""
`reproduce`: compute the reproduction table of Slager et al. (1997) and draw its figures.

    reproduce [--out-dir DIR] [--json FILE] [--no-figures] [--no-sensitivity]

Writes DIR/reproduction.md (and prints it), with --json a JSON list of
{"id", "claim", "paper", "model", "unit", "tolerance", "pass"} objects, and the PNG figures
fig4b.png, fig7.png, fig8.png, fig9.png.  Every number is computed when it runs.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

from ..model.parameters import table_markdown
from . import claims as claims_mod
from .report import all_claims, markdown


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='reproduce', description=__doc__.split('\n')[0])
    ap.add_argument('--out-dir', default='reports/reproduce', help='folder for the md and PNGs')
    ap.add_argument('--json', metavar='FILE', help='also write the table as JSON')
    ap.add_argument('--no-figures', action='store_true')
    ap.add_argument('--no-sensitivity', action='store_true')
    a = ap.parse_args(argv)
    out = pathlib.Path(a.out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        print(f'reproduce: cannot create output folder {out}: {e.strerror}', file=sys.stderr)
        return 2
    claims, sens = all_claims(with_sensitivity=not a.no_sensitivity)
    md = ('# Reproduction of Slager et al. (1997)\n\n' + markdown(claims, sens)
          + '\n\n## Parameters\n\n' + table_markdown() + '\n')
    (out / 'reproduction.md').write_text(md)
    print(md)
    if a.json:
        pathlib.Path(a.json).write_text(json.dumps([c.as_dict() for c in claims], indent=2))
    if not a.no_figures:
        from . import figures
        figures.fig4b(out / 'fig4b.png')
        figures.fig7(out / 'fig7.png')
        figures.fig8(out / 'fig8.png')
        figures.fig9(out / 'fig9.png', claims_mod.free_jaw_impact_velocities())
        print(f'figures written to {out}/fig4b.png, fig7.png, fig8.png, fig9.png')
    return 0


if __name__ == '__main__':
    sys.exit(main())
