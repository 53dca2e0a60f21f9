"""
`synth` and `diagnose`: concealed-effect recording sets and the mismatch finder.

    synth --mechanism NAME[,NAME...]|none --seed N --out DIR [--magnitude M[,M...]]
          [--variant NAME[=VALUE]] [--set NAME=VALUE] [--ramp N_PER_S] [--mechanism-file F]
    diagnose DIR --json REPORT [--mechanism-file F] [--out-dir D] [--budget N]
    diagnose --list-mechanisms
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib
import sys
import time

from ..mechanisms import LIBRARY, PluginError, load_plugin
from ..model.conditions import FSTARTS_N, MOUTH_OPENINGS_M, TRAVELS_M
from .optimize import DEFAULT_BUDGET
from .variants import VARIANTS, parse as parse_variants


def _err(prog, msg) -> int:
    print(f'{prog}: {msg}', file=sys.stderr)
    return 2


def _load_plugins(files) -> list:
    """Load plug-ins in order; a name taken by the library or an earlier one is refused."""
    out = []
    for f in files:
        out.append(load_plugin(f, taken=[m.name for m in out]))
    return out


def _floats(text: str) -> list[float]:
    return [float(x) for x in text.split(',') if x.strip()]


def _setting(text: str) -> tuple[str, float]:
    name, sep, value = text.partition('=')
    if not sep:
        raise argparse.ArgumentTypeError(f'{text!r} is not NAME=VALUE')
    try:
        return name.strip(), float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r}: {value!r} is not a number') from None


def synth_main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='synth', description='Write a recording set (rig bags) '
                                 'with concealed mechanisms (none, one or several) on the '
                                 'registry\'s model or a variant truth model.')
    ap.add_argument('--mechanism', required=True,
                    help='library or plug-in name(s), comma-separated for several effects at '
                         'once, or none')
    ap.add_argument('--seed', type=int, required=True)
    ap.add_argument('--out', required=True, help='folder for the bags (answer key beside it)')
    ap.add_argument('--magnitude', type=_floats, default=None,
                    help='effect size as a fraction 0-1 of the physiological range; one for '
                         'all or one per mechanism, comma-separated (default: random in it)')
    ap.add_argument('--mechanism-file', action='append', default=[],
                    help='a plug-in mechanism (Python file; repeatable)')
    ap.add_argument('--variant', action='append', default=[],
                    help='a structurally different truth model, NAME[=VALUE] (repeatable or '
                         'comma-separated); names: ' + ', '.join(VARIANTS))
    ap.add_argument('--set', dest='settings', type=_setting, action='append', default=[],
                    help='NAME=VALUE of a hidden mechanism\'s parameter (over its magnitude)')
    ap.add_argument('--ramp', type=float, default=0.0,
                    help='the subject\'s force ramp before the release [N/s] (0: a steady hold; '
                         'the rig\'s auto-trigger releases during a 500 N/s ramp)')
    ap.add_argument('--subjects', type=int, default=3)
    ap.add_argument('--repeats', type=int, default=3)
    ap.add_argument('--grid', choices=('standard', 'small', 'paper48'), default='standard',
                    help='standard: 3 forces x 2 openings x 2 travels; small: 40/100 N x '
                         '24.5/33.5 mm x 3.7 mm; paper48: the 48 of the paper')
    a = ap.parse_args(argv)
    # local: the finder's modules take 1.4 s to import; --help and bad input stay instant
    from .bag_writer import write_set
    from .synth import Protocol, synthesize
    try:
        plugins = _load_plugins(a.mechanism_file)
        variants = parse_variants(a.variant)
        grids = {'standard': Protocol(),
                 'small': Protocol((40.0, 100.0), (0.0245, 0.0335), (0.0037,))}
        if a.grid == 'paper48':
            grids['paper48'] = Protocol(FSTARTS_N, MOUTH_OPENINGS_M, TRAVELS_M)
        proto = dataclasses.replace(grids[a.grid], subjects=a.subjects, repeats=a.repeats,
                                    ramp_n_s=a.ramp)
        out = pathlib.Path(a.out)
        if out.exists() and any(out.iterdir()):
            return _err('synth', f'output folder {out} is not empty; choose a new one')
        mags = a.magnitude[0] if a.magnitude and len(a.magnitude) == 1 else a.magnitude
        trials, answer = synthesize(a.mechanism, a.seed, mags, proto, plugins, variants,
                                    dict(a.settings))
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
    ap.add_argument('--budget', type=int, default=None,
                    help=f'optimizer steps per refit (default {DEFAULT_BUDGET})')
    ap.add_argument('--no-progress', action='store_true')
    a = ap.parse_args(argv)
    try:
        plugins = _load_plugins(a.mechanism_file)
    except PluginError as e:
        return _err('diagnose', str(e))
    mechs = list(LIBRARY.values()) + plugins
    if a.list_mechanisms:
        for m in mechs:
            print(f'{m.name}\t{m.summary}')
        return 0
    if not a.bags:
        return _err('diagnose', 'give a folder of bags (or --list-mechanisms)')
    # local: as in synth_main, so that --list-mechanisms and bad input stay instant
    from ..analysis.bags import BagError, read_trials
    from .dataset import group
    from .explain import diagnose
    from .report import write
    t0 = time.time()
    try:
        data = group(read_trials(a.bags))
    except (BagError, ValueError) as e:
        return _err('diagnose', str(e))
    bar = None
    if not a.no_progress:
        from tqdm import tqdm   # local: optional (--no-progress runs without it)
        bar = tqdm(total=None, desc='diagnose', unit='fit', file=sys.stderr)

    def progress(name):
        if bar is not None:
            bar.set_postfix_str(name)
            bar.update(1)
    try:
        d = diagnose(data, mechs, budget=a.budget or DEFAULT_BUDGET, progress=progress)
    except PluginError as e:    # a plug-in that fails at other values: no report is written
        return _err('diagnose', str(e))
    finally:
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
