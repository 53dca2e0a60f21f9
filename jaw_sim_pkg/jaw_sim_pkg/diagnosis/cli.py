"""
`synth` and `diagnose`: concealed-effect recording sets and the mismatch finder.

    synth --mechanism NAME|none --seed N --out DIR [--magnitude M] [--mechanism-file F]
    diagnose DIR --json REPORT [--mechanism-file F] [--out-dir D] [--budget N]
    diagnose --list-mechanisms
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys
import time

from ..mechanisms import LIBRARY, PluginError, load_plugin


def _err(prog, msg) -> int:
    print(f'{prog}: {msg}', file=sys.stderr)
    return 2


def synth_main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='synth', description='Write a recording set (rig bags) '
                                 'with one concealed mechanism, or none.')
    ap.add_argument('--mechanism', required=True, help='library name, a plug-in name, or none')
    ap.add_argument('--seed', type=int, required=True)
    ap.add_argument('--out', required=True, help='folder for the bags (answer key beside it)')
    ap.add_argument('--magnitude', type=float, default=None,
                    help='effect size as a fraction 0-1 of the physiological range '
                         '(default: random in it)')
    ap.add_argument('--mechanism-file', help='a plug-in mechanism (Python file)')
    ap.add_argument('--subjects', type=int, default=3)
    ap.add_argument('--repeats', type=int, default=3)
    ap.add_argument('--grid', choices=('standard', 'small', 'paper48'), default='standard',
                    help='standard: 3 forces x 2 openings x 2 travels; small: 40/100 N x '
                         '24.5/33.5 mm x 3.7 mm; paper48: the 48 of the paper')
    a = ap.parse_args(argv)
    from .bag_writer import write_set
    from .synth import Protocol, synthesize
    try:
        plugin = load_plugin(a.mechanism_file) if a.mechanism_file else None
        proto = Protocol(subjects=a.subjects, repeats=a.repeats)
        if a.grid == 'paper48':
            from ..model.conditions import FSTARTS_N, MOUTH_OPENINGS_M, TRAVELS_M
            proto = Protocol(FSTARTS_N, MOUTH_OPENINGS_M, TRAVELS_M, a.subjects, a.repeats)
        elif a.grid == 'small':
            proto = Protocol((40.0, 100.0), (0.0245, 0.0335), (0.0037,), a.subjects, a.repeats)
        out = pathlib.Path(a.out)
        if out.exists() and any(out.iterdir()):
            return _err('synth', f'output folder {out} is not empty; choose a new one')
        trials, answer = synthesize(a.mechanism, a.seed, a.magnitude, proto, plugin)
    except (PluginError, ValueError) as e:
        return _err('synth', str(e))
    write_set(out, trials)
    key = out.parent / (out.name + '.answer.json')
    key.write_text(json.dumps(answer, indent=2))
    print(f'synth: {len(trials)} trials in {out}; answer key {key}')
    return 0


def diagnose_main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='diagnose', description='Locate, explain and model the '
                                 'mismatch between the jaw model and a set of recordings.')
    ap.add_argument('bags', nargs='?', help='folder of rig bags (or one bag)')
    ap.add_argument('--json', help='write the report as JSON here')
    ap.add_argument('--out-dir', help='folder for report.md and the PNG figures')
    ap.add_argument('--mechanism-file', action='append', default=[],
                    help='add a plug-in mechanism (repeatable)')
    ap.add_argument('--list-mechanisms', action='store_true')
    ap.add_argument('--budget', type=int, default=None, help='model evaluations per refit')
    ap.add_argument('--no-progress', action='store_true')
    a = ap.parse_args(argv)
    try:
        plugins = [load_plugin(f) for f in a.mechanism_file]
    except PluginError as e:
        return _err('diagnose', str(e))
    mechs = list(LIBRARY.values()) + plugins
    if a.list_mechanisms:
        for m in mechs:
            print(f'{m.name}\t{m.summary}')
        return 0
    if not a.bags:
        return _err('diagnose', 'give a folder of bags (or --list-mechanisms)')
    from ..analysis.bags import BagError, read_trials
    from .dataset import group
    from .explain import diagnose
    from .refit import DEFAULT_BUDGET
    from .report import write
    t0 = time.time()
    try:
        data = group(read_trials(a.bags))
    except (BagError, ValueError) as e:
        return _err('diagnose', str(e))
    bar = None
    if not a.no_progress:
        from tqdm import tqdm
        bar = tqdm(total=len(mechs) + 1, desc='diagnose', unit='fit', file=sys.stderr)

    def progress(name):
        if bar is not None:
            bar.set_postfix_str(name)
            bar.update(1)
    d = diagnose(data, mechs, budget=a.budget or DEFAULT_BUDGET, progress=progress)
    if bar is not None:
        bar.close()
    rep = write(d, a.json, a.out_dir)
    print(f'diagnose: verdict {rep["verdict"]}'
          + (f', mechanism {rep["mechanism"]}' if rep['mechanism'] else '')
          + (f'; located {rep["located"]["signal"]} {rep["located"]["t_start_ms"]}-'
             f'{rep["located"]["t_end_ms"]} ms' if rep['located'] else '')
          + f' ({time.time() - t0:.0f} s, {rep["trials"]} trials)')
    return 0


if __name__ == '__main__':
    sys.exit(diagnose_main())
