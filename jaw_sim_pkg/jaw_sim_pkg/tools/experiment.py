"""
The `experiment` executable: the paper's unloading protocol on the simulated rig.

    experiment --out bags/experiment                       # 48 conditions x 10 subjects x 5
    experiment --out /tmp/e --conditions fig5 --subjects 1 --repeats 2 --via rig

Each trial (condition x virtual subject x repeat) is one rig run with auto_trigger (release
at Fstart), sensor noise on and a seed of its own, recorded into one bag
``<condition>_S<subject>_R<repeat>.mcap``.  ``index.csv`` lists every bag with its condition,
subject, repeat, seed and SHA-256; ``experiment.json`` holds the protocol.  A rerun with the
same seed and rig parameters skips every trial whose bag is complete and listed
(resumable), so more conditions, subjects or repeats extend an experiment; a bag being
written is ``*.mcap.part`` until it is complete.

Virtual subjects differ in the model's tuned parameters by the physiological spread of
``diagnosis.synth.SUBJECT_SPREAD`` (seeded per subject); repeats differ in the cocontraction
(Fopeners, trial-to-trial SD) and in the sensor noise.

The trials run as a sweep (``jaw_sim_pkg.sweep``): on a local cluster of ``--workers``
processes (default), on a running dask scheduler (``--scheduler tcp://HOST:8786``) or one
after the other in this process (``--scheduler none``); every bag is the same whichever
runs it, and only this process writes the output folder (the workers send the bags back).

``--via offline`` (default) runs ``rig.lockstep.run_offline`` and writes the bag with the
recorder's writer; ``--via rig`` runs the rig's ROS nodes (simulator, device, recorder) in
this process for each trial.  Both give the same messages (tests/test_experiment.py).

Exit codes: 0 done, 1 a trial failed, 2 bad arguments or an output folder holding another
protocol; one line on stderr, no traceback.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import hashlib
import itertools
import json
import math
import os
import pathlib
import sys
import tempfile
import warnings

import numpy as np
from tqdm import tqdm

from .. import sweep
from ..analysis import bags
from ..diagnosis.synth import OPENER_FORCE_TRIAL_SD_N, SUBJECT_SPREAD, vary_subject
from ..model import Condition, conditions as mc
from ..model.parameters import INDEX, REGISTRY, defaults
from ..recording import offline as offline_bag
from ..recording.offline import MEASUREMENT_TOPICS
from ..rig.config import SPEC, ConfigError, RigConfig, check_condition, condition_values
from ..rig.lockstep import run_offline
from .calibration_session import record_session

INDEX_FIELDS = ('file', 'condition', 'fstart_n', 'mouth_opening_m', 'travel_m', 'subject',
                'repeat', 'seed', 'via', 'messages', 'sha256')
FIG5_CONDITIONS = tuple((f, mo, td) for f in (40.0, 100.0) for mo in (24.5, 33.5)
                        for td in (1.1, 3.7))
RIG_TIMEOUT_S = 300.0


class ExperimentError(Exception):
    """A problem the user must fix (bad arguments, another protocol in the folder)."""


@dataclasses.dataclass(frozen=True)
class TrialPlan:
    """One trial of the protocol."""

    condition: object          # model.Condition
    subject: int               # 1-based
    repeat: int                # 1-based
    seed: int

    @property
    def name(self) -> str:
        """File name of the trial's bag."""
        return f'{self.condition.label}_S{self.subject:02d}_R{self.repeat}.mcap'


def parse_conditions(text: str | None, fstarts=None, openings_mm=None, travels_mm=None):
    """
    Return the conditions to run.

    ``text``: 'all' (the paper's 48), 'fig5' (the 8 of Fig. 5), or comma-separated labels
    such as F40_MO24.5_TD1.1; None takes the grid of ``fstarts`` x ``openings_mm`` x
    ``travels_mm`` (each defaulting to the paper's values).  mm only here, at the edge.
    """
    if text in (None, '', 'all'):
        fs = fstarts or mc.FSTARTS_N
        mos = [m * 1e-3 for m in openings_mm] if openings_mm else mc.MOUTH_OPENINGS_M
        tds = [t * 1e-3 for t in travels_mm] if travels_mm else mc.TRAVELS_M
        return [Condition(float(f), float(m), float(t)) for f, m, t in
                itertools.product(fs, mos, tds)]
    if text == 'fig5':
        return [Condition(f, mo * 1e-3, td * 1e-3) for f, mo, td in FIG5_CONDITIONS]
    out = []
    for label in (s.strip() for s in text.split(',') if s.strip()):
        try:
            f, mo, td = label.split('_')
            if not (f[0] == 'F' and mo[:2] == 'MO' and td[:2] == 'TD'):
                raise ValueError
            out.append(Condition(float(f[1:]), float(mo[2:]) * 1e-3, float(td[2:]) * 1e-3))
        except ValueError:
            raise ExperimentError(f'--conditions: {label!r} is not a condition label like '
                                  'F40_MO24.5_TD1.1 (or all, fig5)') from None
    if not out:
        raise ExperimentError('--conditions names no condition')
    return out


def _seed(*parts) -> int:
    """Return a 32-bit seed from the experiment seed and a trial's coordinates."""
    return int(np.random.SeedSequence([int(p) for p in parts]).generate_state(1)[0])


def subject_parameters(seed: int, subject: int) -> np.ndarray:
    """Parameter vector of virtual subject ``subject`` (1-based): tuned values varied."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x5b1ec7, subject]))
    return vary_subject(defaults(), rng)


def trial_parameters(subject_p: np.ndarray, plan: TrialPlan) -> np.ndarray:
    """Return the subject's parameters with this repeat's cocontraction (Fopeners) variation."""
    rng = np.random.default_rng(np.random.SeedSequence([plan.seed, 0x0be4e7]))
    p = subject_p.copy()
    reg = REGISTRY['opener_force']
    p[INDEX['opener_force']] = float(np.clip(
        p[INDEX['opener_force']] + OPENER_FORCE_TRIAL_SD_N * rng.standard_normal(),
        reg.lower, reg.upper))
    return p


def plan(conditions, subjects: int, repeats: int, seed: int) -> list[TrialPlan]:
    """Every trial, subject by subject, condition by condition, repeat by repeat."""
    out = []
    for s in range(1, subjects + 1):
        for ci, c in enumerate(conditions):
            for r in range(1, repeats + 1):
                key = (round(c.fstart_n * 1e3), round(c.mouth_opening_m * 1e7),
                       round(c.travel_m * 1e7))
                out.append(TrialPlan(c, s, r, _seed(seed, s, *key, r)))
    return out


def rig_config(p: TrialPlan, params, rig_values: dict, bag_path: str):
    """Return the rig configuration of one trial (raises rig.config.ConfigError)."""
    values = {'noise': True, 'auto_trigger': True, 'realtime': False, 'trials': 1,
              'autostart': True, **rig_values,
              **condition_values(p.condition,
                                 ('initial_force', 'mouth_opening', 'travel_distance')),
              'seed': p.seed, 'bag_path': bag_path, 'topics': list(_topics())}
    return RigConfig.from_values(values, params)


def _topics():
    return MEASUREMENT_TOPICS


def experiment_metadata(p: TrialPlan, params, via: str, protocol_seed: int) -> dict:
    """Return the jaw_experiment record: who, which repeat, the subject's parameters."""
    md = {'subject': f'S{p.subject:02d}', 'repeat': p.repeat, 'condition': p.condition.label,
          'trial_seed': p.seed, 'experiment_seed': protocol_seed, 'via': via}
    for name in SUBJECT_SPREAD:
        md[f'param.{name}'] = repr(float(params[INDEX[name]]))
    return md


# --- recording one trial --------------------------------------------------------------------
def record_offline(config, params, path: str, metadata: dict) -> dict:
    """Run the trial with rig.lockstep.run_offline and write its bag; messages per topic."""
    run = run_offline(config, params=params)
    return offline_bag.write(path, run, config, params,
                             {'jaw_experiment': metadata})


def record_rig(config, params, path: str, metadata: dict,
               timeout_s: float = RIG_TIMEOUT_S) -> dict:
    """
    Run one trial on the rig's simulator and device nodes; messages per topic.

    Each trial has an rclpy context of its own, ended with the ``with`` block as in
    ros2/examples (a context costs some 30 ms after the process's first, against seconds
    per trial), so no context outlives the trial that needed it.
    """
    # local: ROS only on this path (the offline path, the default, and its workers need none)
    import rclpy
    from rclpy.context import Context
    from rclpy.logging import LoggingSeverity

    from ..nodes.recorder_node import open_bag
    from ..nodes.rig import RigNodes, make_executor
    with rclpy.init(context=Context()) as ros:
        ctx = ros.context
        executor = make_executor(ctx)     # the rig's own (events executor)
        writer = open_bag(config, params, path, chunk_span_ns=None, overwrite=True)
        rig = RigNodes(config, params, writer, context=ctx)
        try:
            for node in rig.nodes:
                # the nodes' INFO lines (one per event) would break up the progress bar
                node.get_logger().set_level(LoggingSeverity.WARN)
                executor.add_node(node)
            # the nodes record what they publish as they publish it: done = all in the bag
            rig.run_until_recorded(executor, timeout_s=timeout_s)
            writer.add_metadata('jaw_experiment', metadata)
            return dict(writer.counts)
        finally:
            for node in rig.nodes:
                executor.remove_node(node)
            rig.close()
            executor.shutdown()


# --- index and resume ------------------------------------------------------------------------
def sha256(path) -> str:
    """Hex SHA-256 of a file."""
    h = hashlib.sha256()
    with open(path, 'rb') as f:
        for block in iter(lambda: f.read(1 << 20), b''):
            h.update(block)
    return h.hexdigest()


def read_index(out: pathlib.Path) -> dict:
    """Return file -> row of index.csv (empty when there is none)."""
    path = out / 'index.csv'
    if not path.exists():
        return {}
    with open(path, newline='', encoding='utf-8') as f:
        return {row['file']: row for row in csv.DictReader(f)}


def write_index(out: pathlib.Path, rows: dict, order: list) -> None:
    """Write index.csv atomically (a kill never leaves half an index)."""
    tmp = out / 'index.csv.part'
    with open(tmp, 'w', newline='', encoding='utf-8') as f:
        w = csv.DictWriter(f, fieldnames=INDEX_FIELDS)
        w.writeheader()
        for name in order:
            if name in rows:
                w.writerow({k: rows[name].get(k, '') for k in INDEX_FIELDS})
        for name in sorted(set(rows) - set(order)):
            w.writerow({k: rows[name].get(k, '') for k in INDEX_FIELDS})
    os.replace(tmp, out / 'index.csv')


def _complete(path: pathlib.Path) -> dict | None:
    """Messages per topic of a readable, uncut bag whose trial reached TRIAL_DONE, else None."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter('ignore', bags.TruncatedBagWarning)
            sc = bags.scan(path)
            events = bags.decode(sc, (bags.TOPIC_EVENTS,)).get(bags.TOPIC_EVENTS, [])
    except bags.BagError:
        return None
    if sc.truncated or not any(m.event == bags.TRIAL_DONE for _, m in events):
        return None
    return sc.counts()


def _experiment_record(path) -> dict:
    try:
        return bags.scan(path).metadata.get('jaw_experiment', {})
    except bags.BagError:
        return {}


def _index_row(p: TrialPlan, via: str, counts: dict, digest: str) -> dict:
    c = p.condition
    return {'file': p.name, 'condition': c.label, 'fstart_n': repr(c.fstart_n),
            'mouth_opening_m': repr(c.mouth_opening_m), 'travel_m': repr(c.travel_m),
            'subject': f'S{p.subject:02d}', 'repeat': p.repeat, 'seed': p.seed, 'via': via,
            'messages': sum(counts.values()), 'sha256': digest}


def protocol_record(args, conditions) -> dict:
    """Return what makes two runs one experiment (not ``--via``: both give one result)."""
    return {'conditions': [c.label for c in conditions], 'subjects': args.subjects,
            'repeats': args.repeats, 'seed': args.seed,
            'rig_parameters': dict(sorted(args.rig_values.items()))}


def _check_protocol(out: pathlib.Path, proto: dict) -> None:
    path = out / 'experiment.json'
    if path.exists():
        try:
            old = json.loads(path.read_text(encoding='utf-8'))
        except ValueError:
            raise ExperimentError(f'{path}: not valid JSON; remove it or use another --out')
        # a trial's bag depends on the seed and the rig's parameters only (not on which
        # other trials run): more conditions, subjects or repeats extend the same experiment
        old_core = {k: old.get(k) for k in ('seed', 'rig_parameters')}
        new_core = {k: proto[k] for k in old_core}
        if old_core != new_core:
            diff = ', '.join(f'{k} {old_core[k]!r} there, {new_core[k]!r} now'
                             for k in old_core if old_core[k] != new_core[k])
            raise ExperimentError(f'{out} holds an experiment with another protocol ({diff}); '
                                  'use another --out to keep both')
        proto = {**proto,
                 'conditions': list(dict.fromkeys(old.get('conditions', [])
                                                  + proto['conditions'])),
                 'subjects': max(proto['subjects'], old.get('subjects') or 0),
                 'repeats': max(proto['repeats'], old.get('repeats') or 0)}
    tmp = out / 'experiment.json.part'
    tmp.write_text(json.dumps(proto, indent=1) + '\n', encoding='utf-8')
    os.replace(tmp, path)


def record_trial(p: TrialPlan, protocol_seed: int, rig_values: dict, via: str,
                 bag_path: str) -> dict:
    """
    Record one trial (a sweep task): {'bag': its bytes, 'counts', 'via'}, or {'failed'}.

    The bag is written in a temporary folder of the process that runs the task and comes
    back as bytes, so the workers need no access to the output folder; its configuration
    and metadata name ``bag_path``, where the client stores it.
    """
    params = trial_parameters(subject_parameters(protocol_seed, p.subject), p)
    try:
        cfg = rig_config(p, params, rig_values, bag_path)
    except ConfigError as error:
        return {'failed': f'skipped, the subject cannot hold this bite ({error})'}
    md = experiment_metadata(p, params, via, protocol_seed)
    with tempfile.TemporaryDirectory(prefix='experiment-') as tmp:
        part = str(pathlib.Path(tmp) / p.name)
        try:
            if via == 'rig':
                counts = record_rig(cfg, params, part, md)
            else:
                counts = record_offline(cfg, params, part, md)
        except (RuntimeError, OSError, ValueError) as error:
            # one trial's failure must not cost the others; the rerun retries it
            return {'failed': f'failed ({type(error).__name__}: {error})'}
        return {'bag': pathlib.Path(part).read_bytes(), 'counts': counts, 'via': via}


class BagStore:
    """
    The sweep's store of an experiment: each trial's bag and its row of index.csv.

    ``save`` writes the bag as ``<bag>.part``, renames it, then rewrites the index (each
    step atomic), so a kill leaves either the complete bag or none; a failed trial is
    reported and stays to do.
    """

    def __init__(self, out: pathlib.Path, rows: dict, order: list, plans: dict, say):
        self.out, self.rows, self.order, self.plans, self.say = out, rows, order, plans, say
        self.failed = 0

    def prepare(self) -> None:
        """Nothing to do: run() has cleaned the folder and read its index."""

    def has(self, task_id: str) -> bool:
        """Return whether the trial's bag is recorded and listed."""
        return task_id in self.rows

    def save(self, task_id: str, result: dict) -> None:
        """Store one trial's bag and index row, or report its failure."""
        if 'failed' in result:
            self.failed += 1
            self.say(f'experiment: {task_id}: {result["failed"]}')
            return
        part = self.out / (task_id + '.part')
        part.write_bytes(result['bag'])
        os.replace(part, self.out / task_id)
        digest = hashlib.sha256(result['bag']).hexdigest()
        self.rows[task_id] = _index_row(self.plans[task_id], result['via'], result['counts'],
                                        digest)
        write_index(self.out, self.rows, self.order)

    def load(self, task_id: str):
        """Return the trial's index row (None for a failed trial)."""
        return self.rows.get(task_id)


def run(args) -> int:
    """Run (or resume) the experiment described by parsed ``args``."""
    conditions = parse_conditions(args.conditions, args.fstart, args.mouth_opening,
                                  args.travel)
    try:
        with sweep.Engine(args.scheduler, args.workers) as engine:
            return _record(args, conditions, engine)
    except sweep.SweepError as error:
        raise ExperimentError(str(error)) from None


def _record(args, conditions, engine) -> int:
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    _check_protocol(out, protocol_record(args, conditions))
    for stale in out.glob('*.mcap.part'):     # a trial a kill interrupted: record it again
        stale.unlink()
    if args.calibration_repeats:
        # the device characterised before the subject bites (tools/calibration_session.py)
        record_session(out, RigConfig.from_values({'noise': True, **args.rig_values}),
                       args.calibration_repeats, args.seed)
    trials = plan(conditions, args.subjects, args.repeats, args.seed)
    rows = read_index(out)
    order = [p.name for p in trials]
    todo = []
    for p in trials:
        bag = out / p.name
        row = rows.get(p.name)
        if bag.exists() and row and row.get('sha256') == sha256(bag):
            continue
        counts = _complete(bag) if bag.exists() else None
        if counts is not None:
            # recorded, but the kill came before the index was written
            md = _experiment_record(bag)
            rows[p.name] = _index_row(p, md.get('via', ''), counts, sha256(bag))
            continue
        rows.pop(p.name, None)
        todo.append(p)
    write_index(out, rows, order)
    bar = tqdm(total=len(trials), initial=len(trials) - len(todo), unit='trial',
               desc=f'experiment ({args.via})', file=sys.stderr, dynamic_ncols=True,
               disable=args.quiet)
    store = BagStore(out, rows, order, {p.name: p for p in todo},
                     lambda line: bar.write(line, file=sys.stderr))

    def progress(done, total, name):
        bar.set_postfix_str(name[:-5], refresh=False)
        bar.update(1)
    tasks = [sweep.Task(p.name, record_trial,
                        {'p': p, 'protocol_seed': args.seed, 'rig_values': args.rig_values,
                         'via': args.via, 'bag_path': str(out / p.name)}) for p in todo]
    try:
        engine.run(tasks, store, progress=progress)
    finally:
        bar.close()
    done = sum(1 for p in trials if p.name in rows)
    print(f'experiment: {done} of {len(trials)} trials recorded in {out} (index.csv)'
          + (f'; {store.failed} failed' if store.failed else ''), file=sys.stderr)
    return 1 if store.failed else 0


def _rig_value(text: str):
    """NAME=VALUE of a rig parameter (CLI units, as ``rig --ros-args -p``)."""
    if '=' not in text:
        raise argparse.ArgumentTypeError(f'{text!r} is not NAME=VALUE')
    name, value = text.split('=', 1)
    low = value.lower()
    if low in ('true', 'false'):
        return name, low == 'true'
    for kind in (int, float):
        try:
            return name, kind(value)
        except ValueError:
            pass
    return name, value


def parser() -> argparse.ArgumentParser:
    """Return the command line of `experiment`."""
    first, examples = __doc__.strip().split('\n\n')[:2]
    p = argparse.ArgumentParser(prog='experiment', description=f'{first}\n\n{examples}',
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--out', default='bags/experiment', help='folder of the bags and index.csv '
                   '(default %(default)s)')
    p.add_argument('--via', choices=('offline', 'rig'), default='offline',
                   help='run_offline + the recorder\'s writer, or the rig\'s ROS nodes')
    p.add_argument('--conditions', default=None,
                   help='all (48), fig5 (8) or labels F40_MO24.5_TD1.1,... (default: the grid '
                        'of --fstart x --mouth-opening x --travel)')
    p.add_argument('--fstart', type=float, nargs='+', help='initial forces [N]')
    p.add_argument('--mouth-opening', type=float, nargs='+', help='mouth openings [mm]')
    p.add_argument('--travel', type=float, nargs='+', help='travel distances [mm]')
    p.add_argument('--subjects', type=int, default=10, help='virtual subjects (default 10)')
    p.add_argument('--repeats', type=int, default=5, help='repeats per condition (default 5)')
    p.add_argument('--seed', type=int, default=0, help='experiment seed (default 0)')
    p.add_argument('--calibration-repeats', type=int, default=0,
                   help='calibration trials per fixture before the subjects (the lower bar '
                        'released against known springs, no subject; default 0: none)')
    p.add_argument('--rig-param', dest='rig_params', type=_rig_value, action='append',
                   default=[], metavar='NAME=VALUE',
                   help='rig parameter in CLI units, e.g. ramp_rate=2000 (repeatable)')
    p.add_argument('--quiet', action='store_true', help='no progress bar')
    sweep.add_scheduler_argument(p)
    return p


def main(argv=None) -> int:
    """Entry point of the `experiment` executable."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if '--ros-args' in argv:           # `ros2 run` may append ROS arguments; not ours
        argv = argv[:argv.index('--ros-args')]
    try:
        args = parser().parse_args(argv)
    except SystemExit as exc:
        return 2 if exc.code else 0
    args.rig_values = dict(args.rig_params)
    try:
        _validate(args)
        return run(args)
    except ExperimentError as error:
        print(f'experiment: {error}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print('experiment: interrupted; run the same command again to resume',
              file=sys.stderr)
        return 130


def _validate(args) -> None:
    if args.calibration_repeats < 0:
        raise ExperimentError(f'--calibration-repeats {args.calibration_repeats}: must be 0 '
                              'or more')
    if args.subjects < 1 or args.repeats < 1:
        raise ExperimentError('--subjects and --repeats must be at least 1')
    fixed = {'initial_force', 'mouth_opening', 'travel_distance', 'seed', 'bag_path',
             'topics', 'trials', 'autostart'}
    for name in args.rig_values:
        if name not in SPEC:
            raise ExperimentError(f'--rig-param {name}: unknown rig parameter; known: '
                                  f'{", ".join(sorted(set(SPEC) - fixed))}')
        if name in fixed:
            raise ExperimentError(f'--rig-param {name}: set by the protocol, not settable')
    for opt, values in (('--fstart', args.fstart), ('--mouth-opening', args.mouth_opening),
                        ('--travel', args.travel)):
        if values and not all(math.isfinite(v) and v > 0 for v in values):
            raise ExperimentError(f'{opt}: every value must be a positive number')
    try:
        RigConfig.from_values(args.rig_values)
    except ConfigError as error:
        raise ExperimentError(f'--rig-param: {error}') from None
    for c in parse_conditions(args.conditions, args.fstart, args.mouth_opening, args.travel):
        try:
            check_condition(c)
        except ConfigError as error:
            raise ExperimentError(f'condition {c.label}: {error}') from None


if __name__ == '__main__':
    sys.exit(main())
