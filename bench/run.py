"""
Benchmarks of issue 7: model, batch, fit, rig and mismatch finder, as same-run ratios.

    make bench                      (bootstrap, OpenSim from bench/requirements.txt, this)
    source ros2_ws/env.sh && python bench/run.py [--quick] [--repeats N]

Everything is measured in one run on this machine: our numbers and the baselines'.  Each
timing is the median of N repeats (N is printed); slow baselines get fewer repeats or a
subset of the conditions, extrapolated, and the table says which.  Rows:

1. one unloading trial (F 100 N, MO 33.5 mm, TD 3.7 mm): 5 ms static bite, release,
   unloading until the lower bar reaches its end stop, output every 0.1 ms
   (``model.simulate(..., after_impact_s=0)``); 1b. the free-jaw trial to 8 mm travel, the
   case where all three implementations integrate the same equations as far as they can;
2. the 48 conditions of ``model.experiment_grid()`` in one ``model.simulate_batch`` call;
3. a bounded Nelder-Mead fit of the paper's seven tuned parameters to a synthetic target
   made by the model on the 48 conditions (``FIT_EVALUATIONS`` evaluations, each one batch);
4. the rig's real-time factor at 10 kHz with ``realtime:=false``, measured by the rig's own
   ``bench/rig_realtime.py`` (recording a bag, without one, and in-process);
5. the mismatch finder (``diagnosis.explain.diagnose``) on a synthesized 48-condition set.

Baselines: (a) ``solve_ivp`` RK45 on ``python_rhs.PythonRhs`` (checked equal to our rhs
first); (b) OpenSim 4.6 with two Millard muscles (``opensim_jaw``), with Millard's default
fibre damping and with none; (c) the flop limit (``flops``).  The table goes to stdout and to
``bench/out/results.md`` (with ``results.json``); bench/out/ is git-ignored.  Exit code 1
when a correctness check fails (rhs transcription, convergence, the counting run equal to
the model, solve_ivp agreement: one FAILED line with the numbers); missed speed
targets are reported, not failed.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import importlib.metadata
import json
import math
import os
import pathlib
import platform
import statistics
import sys
import tempfile
import time

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import numba  # noqa: E402
import numpy as np  # noqa: E402
import scipy  # noqa: E402
from scipy.optimize import minimize  # noqa: E402

from jaw_sim_pkg import model  # noqa: E402
from jaw_sim_pkg.analysis.bags import read_trials  # noqa: E402
from jaw_sim_pkg.diagnosis import dataset, explain, predict, synth  # noqa: E402
from jaw_sim_pkg.diagnosis.bag_writer import write_set  # noqa: E402
from jaw_sim_pkg.fitting.bounded import to_bounded, to_unbounded  # noqa: E402
from jaw_sim_pkg.mechanisms import LIBRARY  # noqa: E402
from jaw_sim_pkg.model import conditions as mc  # noqa: E402
from jaw_sim_pkg.model.conditions import ConditionError  # noqa: E402
from jaw_sim_pkg.model.parameters import INDEX, NAMES, REGISTRY  # noqa: E402
from jaw_sim_pkg.rig import config as rc  # noqa: E402
from jaw_sim_pkg.rig import lockstep as ls  # noqa: E402

import flops  # noqa: E402
import ivp_baseline  # noqa: E402
import python_rhs  # noqa: E402
import rig_realtime  # noqa: E402

OUT_DIR = HERE / 'out'
AGREEMENT_REL = 1e-3            # ours vs solve_ivp impact velocity
RHS_TOLERANCE = 1e-9            # Python rhs vs numba rhs
FIT_EVALUATIONS = 60
TUNED = tuple(n for n in NAMES if REGISTRY[n].kind == 'tuned'
              and REGISTRY[n].lower < REGISTRY[n].upper)
TARGET_IVP = 200.0              # 48-batch at least this much faster than 48 solve_ivp runs
TARGET_OPENSIM = 10.0           # ... than 48 OpenSim runs
TARGET_LIMIT = 10.0             # ... and within this factor of the flop limit
TARGET_FINDER_S = 120.0         # issue 6: a 48-condition diagnosis, full library
HIDDEN_MECHANISM = 'unloading_reflex'
DECOYS = None                   # candidate mechanisms besides the hidden one (None: all)


# --- timing -------------------------------------------------------------------------------------
@dataclasses.dataclass
class Timing:
    """Repeated wall-clock times [s] of one measurement."""

    samples: list
    scale: float = 1.0          # extrapolation factor applied to every sample
    note: str = ''

    @property
    def median(self) -> float:
        return statistics.median(self.samples) * self.scale

    @property
    def n(self) -> int:
        return len(self.samples)

    def text(self) -> str:
        s = f'{fmt_s(self.median)} (N={self.n}'
        if self.n > 1:
            lo, hi = min(self.samples) * self.scale, max(self.samples) * self.scale
            s += f', {fmt_s(lo)}-{fmt_s(hi)}'
        s += ')'
        if self.note:
            s += f' {self.note}'
        return s


def timeit(fn, repeats: int, warmup: int = 1) -> Timing:
    """Time ``fn()`` ``repeats`` times after ``warmup`` untimed calls."""
    for _ in range(warmup):
        fn()
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return Timing(out)


def fmt_s(t: float | None) -> str:
    """Format a duration [s] with a unit that keeps three significant digits."""
    if t is None or not math.isfinite(t):
        return 'n/a'
    if t >= 1.0:
        return f'{t:.3g} s'
    if t >= 1e-3:
        return f'{t * 1e3:.3g} ms'
    return f'{t * 1e6:.3g} us'


def fmt_ratio(r: float | None) -> str:
    """Format a ratio."""
    if r is None or not math.isfinite(r):
        return 'n/a'
    return f'{r:.3g}x'


def threads(n: int | None):
    """Set numba's thread count (None: the default, one per core)."""
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS if n is None else n)


def say(msg: str) -> None:
    """Print one progress line with the time since the start."""
    print(f'[{time.perf_counter() - T0:6.1f} s] {msg}', flush=True)


T0 = time.perf_counter()


class CheckFailed(Exception):
    """A correctness check of the benchmark failed: its timings would not mean what they say."""


def check(ok: bool, what: str) -> None:
    """Raise CheckFailed saying ``what`` (with its numbers) unless ``ok`` (never removed by -O)."""
    if not ok:
        raise CheckFailed(what)


# --- rows ---------------------------------------------------------------------------------------
@dataclasses.dataclass
class Row:
    """One line of the table: our time, the baselines' and the flop limit."""

    name: str
    ours: Timing | None
    ivp: Timing | None = None
    osim: Timing | None = None          # Millard's default fibre damping
    osim0: Timing | None = None         # no fibre damping
    limit_s: float | None = None
    limit_strict_s: float | None = None  # transcendentals as flops (flops.TRANSCENDENTAL_FLOPS)
    ours_text: str | None = None        # instead of a time (the rig's real-time factor)

    def ratios(self) -> dict:
        ours = self.ours.median if self.ours else None

        def r(a, b):
            return a / b if a is not None and b else None
        return {'ivp': r(self.ivp.median if self.ivp else None, ours),
                'osim': r(self.osim.median if self.osim else None, ours),
                'osim0': r(self.osim0.median if self.osim0 else None, ours),
                'limit': r(ours, self.limit_s), 'limit_strict': r(ours, self.limit_strict_s)}


def one_trial_rows(args, p, osim_mod, rates):
    """Rows 1 and 1b: one trial with the lower bar, and the free jaw to 8 mm."""
    rows, agreement = [], {}
    for label, cond in (('1. one trial (F100 MO33.5 TD3.7, static 5 ms + to end stop)',
                         model.Condition(100.0, 0.0335, 0.0037)),
                        ('1b. one free-jaw trial (F100 MO33.5, static 5 ms + to 8 mm)',
                         model.Condition(100.0, 0.0335, 0.008, free_jaw=True))):
        say(f'row {label[:3]} ours')
        trial = model.simulate(cond, after_impact_s=0.0)
        check(trial.converged, f'row {label[:3]}: model.simulate did not converge for '
                               f'{cond.label}')
        duration_s = float(trial.t[-1] - trial.t[0])
        threads(None)
        ours = timeit(lambda: model.simulate(cond, after_impact_s=0.0), args.repeats * 4)
        threads(1)
        ours1 = timeit(lambda: model.simulate(cond, after_impact_s=0.0), args.repeats * 4)
        threads(None)
        say(f'row {label[:3]} solve_ivp')
        ivp_res = ivp_baseline.simulate_ivp(cond, p)
        ivp_default = ivp_baseline.simulate_ivp(cond, p, rtol=1e-3, atol=1e-6)  # scipy's
        ivp = timeit(lambda: ivp_baseline.simulate_ivp(cond, p), max(3, args.repeats))
        counts = flops.count_evaluations([cond], p)
        check(counts.impact_velocities_m_s[0] == trial.impact_velocity_m_s,
              f'row {label[:3]}: the counting run gives impact velocity '
              f'{counts.impact_velocities_m_s[0]!r} m/s, the model {trial.impact_velocity_m_s!r} '
              f'm/s for {cond.label} (they must be bitwise equal)')
        limit = (flops.limit_s(counts, rates),
                 flops.limit_s(counts, rates, flops.TRANSCENDENTAL_FLOPS))
        osim = osim0 = None
        os_res = {}
        if osim_mod is not None:
            say(f'row {label[:3]} OpenSim')
            free = model.Condition(cond.fstart_n, cond.mouth_opening_m, 0.008, free_jaw=True)
            for key, damping in (('osim', osim_mod.DEFAULT_FIBER_DAMPING), ('osim0', 0.0)):
                jm = osim_mod.JawModel(p, free, fiber_damping=damping)
                t = timeit(lambda: jm.simulate(duration_s),
                           max(3, args.repeats) if key == 'osim' else max(2, args.repeats // 2))
                if cond.free_jaw:     # the same case: find the 8 mm crossing (untimed)
                    man = jm.simulate(0.060)
                    os_res[key] = dict(zip(('impact_time_s', 'impact_velocity_m_s'),
                                           jm.impact(man, 0.008)))
                    os_res[key]['peak_velocity_m_s'] = float(np.max(
                        man.getStatesTable().getDependentColumn(osim_mod.U_PATH).to_numpy()))
                    os_res[key]['activations'] = jm.activation
                if key == 'osim':
                    osim = t
                else:
                    osim0 = t
        rows.append(Row(label, ours, ivp, osim, osim0, *limit))
        rows.append(Row(label.split(' ')[0] + ' same, 1 thread', ours1, ivp, osim, osim0,
                        *limit))
        agreement[cond.label] = {
            'simulated_s': duration_s,
            'ours': {'impact_time_s': trial.impact_time_s,
                     'impact_velocity_m_s': trial.impact_velocity_m_s},
            'solve_ivp': {k: ivp_res[k] for k in ('impact_time_s', 'impact_velocity_m_s',
                                                  'nfev')},
            'solve_ivp_default_tolerances': {k: ivp_default[k] for k in (
                'impact_time_s', 'impact_velocity_m_s', 'nfev')},
            'opensim_free_jaw': os_res, 'counts': dataclasses.asdict(counts)}
    return rows, agreement


def batch_rows(args, p, osim_mod, rates, grid):
    """Row 2: the 48-condition batch, and everything rows 3 and 5 extrapolate from."""
    say('row 2 ours')
    trials = model.simulate_batch(grid, after_impact_s=0.0)
    failed = [c.label for c, t in zip(grid, trials) if not t.converged]
    check(not failed, f'row 2: simulate_batch did not converge for {len(failed)} of '
                      f'{len(grid)} conditions ({", ".join(failed[:3])})')
    durations = [float(t.t[-1] - t.t[0]) for t in trials]
    threads(None)
    ours = timeit(lambda: model.simulate_batch(grid, after_impact_s=0.0), args.repeats)
    threads(1)
    ours1 = timeit(lambda: model.simulate_batch(grid, after_impact_s=0.0), args.repeats)
    threads(None)

    say(f'row 2 solve_ivp on {len(args.ivp_subset)} of {len(grid)} conditions')
    ivp_times, ivp_v, nfev = [], {}, 0
    for i in args.ivp_subset:
        t0 = time.perf_counter()
        res = ivp_baseline.simulate_ivp(grid[i], p)
        ivp_times.append(time.perf_counter() - t0)
        ivp_v[i] = res['impact_velocity_m_s']
        nfev += res['nfev']
    k = len(grid) / len(args.ivp_subset)
    ivp = Timing([sum(ivp_times)], scale=k,
                 note='' if k == 1 else f'[{len(args.ivp_subset)} conditions x {k:g}]')
    rel = {grid[i].label: ivp_v[i] / trials[i].impact_velocity_m_s - 1.0 for i in ivp_v}
    # whose error is it: the worst three again with RK45 at tight tolerances (untimed)
    tight = {}
    for i in sorted(ivp_v, key=lambda i: -abs(rel[grid[i].label]))[:3]:
        res = ivp_baseline.simulate_ivp(grid[i], p, rtol=1e-9, atol=ivp_baseline.ATOL * 1e-3)
        tight[grid[i].label] = {
            'rk45_rtol_1e-6': rel[grid[i].label],
            'rk45_rtol_1e-9': res['impact_velocity_m_s'] / trials[i].impact_velocity_m_s - 1.0}

    say(f'row 2 flop count (counting run on {len(args.count_subset)} conditions)')
    counts = flops.count_evaluations([grid[i] for i in args.count_subset], p)
    k_count = len(grid) / len(args.count_subset)
    ours_v = np.array([trials[i].impact_velocity_m_s for i in args.count_subset])
    counted_v = np.asarray(counts.impact_velocities_m_s)
    worst = int(np.argmax(np.abs(counted_v - ours_v) / np.abs(ours_v)))
    check(np.allclose(counted_v, ours_v, rtol=1e-12, atol=0.0),
          f'row 2: the counting run\'s impact velocity differs from the batch\'s by '
          f'{abs(counted_v[worst] / ours_v[worst] - 1):.3g} (relative, allowed 1e-12) at '
          f'{grid[args.count_subset[worst]].label}')
    limit = (flops.limit_s(counts, rates) * k_count,
             flops.limit_s(counts, rates, flops.TRANSCENDENTAL_FLOPS) * k_count)

    osim = osim0 = None
    n_min = 0
    if osim_mod is not None:
        say('row 2 OpenSim (default damping, all conditions)')
        models = [osim_mod.JawModel(p, model.Condition(c.fstart_n, c.mouth_opening_m, 0.008,
                                                       free_jaw=True)) for c in grid]

        def run_all():
            for jm, d in zip(models, durations):
                jm.simulate(d)
        osim = timeit(run_all, max(2, args.repeats // 2), warmup=0)
        n_min = sum(1 for jm in models if 'closer' in jm.at_minimum_activation)
        say(f'row 2 OpenSim (no damping, {len(args.osim0_subset)} conditions)')
        t_sum = 0.0
        for i in args.osim0_subset:
            c = grid[i]
            jm = osim_mod.JawModel(p, model.Condition(c.fstart_n, c.mouth_opening_m, 0.008,
                                                      free_jaw=True), fiber_damping=0.0)
            t0 = time.perf_counter()
            jm.simulate(durations[i])
            t_sum += time.perf_counter() - t0
        k0 = len(grid) / len(args.osim0_subset)
        osim0 = Timing([t_sum], scale=k0,
                       note='' if k0 == 1 else f'[{len(args.osim0_subset)} conditions x {k0:g}]')
    rows = [Row('2. 48-condition batch (simulate_batch, default threads)', ours, ivp, osim,
                osim0, *limit),
            Row('2. same, 1 thread', ours1, ivp, osim, osim0, *limit)]
    info = {'durations_s': durations, 'ivp_relative_difference': rel, 'ivp_nfev': nfev,
            'ivp_tight': tight, 'osim_minimum_activation': n_min,
            'ivp_per_trial_s': sum(ivp_times) / len(ivp_times),
            'counts': dataclasses.asdict(counts), 'count_scale': k_count,
            'impact_velocities_m_s': [t.impact_velocity_m_s for t in trials]}
    return rows, info


def _features(trials) -> np.ndarray:
    """Impact time and velocity and the bite force every 0.5 ms to 5 ms after release."""
    out = []
    for tr in trials:
        out.append([tr.impact_time_s / 1e-5, tr.impact_velocity_m_s / 1e-3]
                   + [tr.at('f_output_n', t) / 0.1 for t in np.arange(1, 11) * 5e-4])
    return np.array(out)


def fit_row(args, grid, batch_row: Row):
    """Row 3: a bounded Nelder-Mead fit of the tuned parameters to a synthetic target."""
    say(f'row 3 fit ({args.fit_evaluations} evaluations)')
    p_true = model.defaults()
    target = _features(model.simulate_batch(grid, p_true, after_impact_s=0.0))
    idx = np.array([INDEX[n] for n in TUNED])
    lo = np.array([REGISTRY[n].lower for n in TUNED])
    hi = np.array([REGISTRY[n].upper for n in TUNED])
    start = np.clip(p_true[idx] * 1.15, lo + 0.05 * (hi - lo), hi - 0.05 * (hi - lo))
    eval_s = []

    def cost(z):
        t0 = time.perf_counter()
        p = p_true.copy()
        p[idx] = to_bounded(z, lo, hi)
        try:
            r = _features(model.simulate_batch(grid, p, after_impact_s=0.0)) - target
            c = float(np.sum(np.minimum(np.nan_to_num(r, nan=1e3) ** 2, 1e6)))
        except (ConditionError, RuntimeError):
            c = 1e9
        eval_s.append(time.perf_counter() - t0)
        return c

    c0 = cost(to_unbounded(start, lo, hi))
    eval_s.clear()
    t0 = time.perf_counter()
    res = minimize(cost, to_unbounded(start, lo, hi), method='Nelder-Mead',
                   options={'maxfev': args.fit_evaluations, 'adaptive': True, 'xatol': 0.0,
                            'fatol': 0.0})
    total = time.perf_counter() - t0
    n = len(eval_s)
    per_ivp = batch_row.ivp.median if batch_row.ivp else None
    row = Row(f'3. fit, {n} evaluations x 48 conditions (total)', Timing([total]),
              Timing([per_ivp * n], note='[extrapolated: evaluations x row 2]')
              if per_ivp else None,
              Timing([batch_row.osim.median * n], note='[extrapolated]')
              if batch_row.osim else None,
              Timing([batch_row.osim0.median * n], note='[extrapolated]')
              if batch_row.osim0 else None,
              batch_row.limit_s * n if batch_row.limit_s else None,
              batch_row.limit_strict_s * n if batch_row.limit_strict_s else None)
    info = {'parameters': TUNED, 'evaluations': n, 'total_s': total,
            'evaluations_per_s': n / total, 'median_evaluation_s': statistics.median(eval_s),
            'cost_start': c0, 'cost_end': float(res.fun),
            'start': dict(zip(TUNED, start.tolist())),
            'end': dict(zip(TUNED, to_bounded(res.x, lo, hi).tolist())),
            'true': dict(zip(TUNED, p_true[idx].tolist()))}
    return row, info


# --- the rig ------------------------------------------------------------------------------------
def rig_rows(args):
    """Row 4: real-time factor of the rig, measured by the rig's own bench/rig_realtime.py."""
    rig_once = rig_realtime._rig_once
    common = ['initial_force:=100.0', 'auto_trigger:=true', 'realtime:=false',
              'sample_rate_hz:=10000.0']
    cfg = rc.RigConfig.from_values({'initial_force': 100.0, 'auto_trigger': True,
                                    'realtime': False, 'sample_rate_hz': 10000.0})
    ls.run_offline(cfg)                      # warm, as in a running rig
    OUT_DIR.mkdir(exist_ok=True)
    bag = OUT_DIR / 'rig_bench.mcap'
    runs = {'rig + bag': [], 'rig, no bag': [], 'lockstep': []}
    errors = []
    say(f'row 4 rig x{args.rig_repeats} (bench/rig_realtime.py: with a bag, without, in-process)')
    for _ in range(args.rig_repeats):
        for key, params in (('rig + bag', common + [f'bag_path:={bag}']),
                            ('rig, no bag', common + ['bag_path:=none'])):
            try:
                sim_s, wall_s, _ = rig_once(params)
                runs[key].append((sim_s, wall_s))
            except Exception as error:  # the rig is in progress: report, do not stop
                errors.append(f'{key}: {type(error).__name__}: {str(error)[-300:]}')
        t0 = time.perf_counter()
        run = ls.run_offline(cfg)
        runs['lockstep'].append((float(run.jaw_sample[-1]) * rc.DT_S, time.perf_counter() - t0))
    bag.unlink(missing_ok=True)
    rows = []
    labels = {'rig + bag': '4. rig executable, realtime:=false, 10 kHz, recording a bag',
              'rig, no bag': '4. same, bag_path:=none',
              'lockstep': '4. same lockstep in-process (run_offline, no ROS)'}
    rtf = {k: (statistics.median(s for s, _ in v) / statistics.median(w for _, w in v))
           if v else None for k, v in runs.items()}
    for key, label in labels.items():
        if not runs[key]:
            rows.append(Row(label, None, ours_text=f'failed: {errors[:1]}'))
            continue
        t = Timing([w for _, w in runs[key]])
        sim_s = statistics.median(s for s, _ in runs[key])
        ratio = (f'; {rtf[key] / rtf["lockstep"]:.2f} x the lockstep of this run'
                 if key != 'lockstep' and rtf['lockstep'] else '')
        rows.append(Row(label, t, ours_text=f'RTF {sim_s / t.median:.3g} ({fmt_s(sim_s)} '
                                            f'simulated in {t.text()}{ratio})'))
    info = {k: {'simulated_s': [s for s, _ in v], 'wall_s': [w for _, w in v],
                'rtf': rtf[k]} for k, v in runs.items()}
    info['errors'] = errors
    info['target'] = 'rig + bag RTF >= 5 (issue 14)'
    rows.append(_soak_row(args, rig_realtime, info))
    return rows, info


def _soak_row(args, rig_realtime, info) -> Row:
    """Row 4 soak: the rig for args.soak_seconds, stopped by SIGINT; sent = recorded, gaps."""
    label = f'4. soak {args.soak_seconds:g} s wall (realtime:=false, stopped by SIGINT)'
    say(label)
    try:
        r = rig_realtime.soak(args.soak_seconds, str(OUT_DIR / 'rig_soak.mcap'))
    except Exception as error:  # report, do not stop the bench
        info['soak'] = {'error': str(error)[-300:]}
        return Row(label, None, ours_text=f'failed: {str(error)[-200:]}')
    finally:
        (OUT_DIR / 'rig_soak.mcap').unlink(missing_ok=True)
    info['soak'] = r
    same = r['published'] == r['recorded'] == r['in_bag']
    return Row(label, None, ours_text=(
        f'{r["trials"]} trials, {r["samples"]} sensor samples; messages sent '
        f'{r["published"]} {"=" if same else "!="} recorded {r["recorded"]} (in the bag '
        f'{r["in_bag"]}); {r["gaps"]} gaps, {r["duplicates"]} duplicates, '
        f'{r["released"]} RELEASED for {r["done"]} trials done'))


# --- the mismatch finder -----------------------------------------------------------------------
def diagnosis_row(args, batch_info):
    """Row 5: the mismatch finder on a synthesized 48-condition set (when it exists)."""
    name = '5. mismatch finder, 48-condition set'
    if args.diagnosis_decoys is not None and args.diagnosis_decoys < 0:
        return Row(name, None, ours_text='skipped (--diagnosis-decoys -1)'), {}
    say('row 5 mismatch finder')
    proto = synth.Protocol(fstarts_n=mc.FSTARTS_N, mouth_openings_m=mc.MOUTH_OPENINGS_M,
                           travels_m=mc.TRAVELS_M, subjects=3, repeats=3)
    counted = {'calls': 0, 'trials': 0}
    original = predict.simulate_batch

    def counting(conds, *a, **kw):
        counted['calls'] += 1
        counted['trials'] += len(conds)
        return original(conds, *a, **kw)

    fits = []
    try:
        t0 = time.perf_counter()
        trials, answer = synth.synthesize(HIDDEN_MECHANISM, seed=3, magnitude=0.6,
                                          protocol=proto)
        tmp = tempfile.TemporaryDirectory(prefix='bench_finder_')
        folder = pathlib.Path(tmp.name) / 'set'
        write_set(folder, trials)
        t_synth = time.perf_counter() - t0
        others = [m for n, m in LIBRARY.items() if n != HIDDEN_MECHANISM]
        n_decoys = len(others) if args.diagnosis_decoys is None else args.diagnosis_decoys
        candidates = [LIBRARY[HIDDEN_MECHANISM]] + others[:n_decoys]
        predict.simulate_batch = counting
        t0 = time.perf_counter()
        # what ``diagnose DIR`` does: read the bags, group by condition, diagnose
        data = dataset.group(read_trials(folder))
        t_read = time.perf_counter() - t0
        last = [time.perf_counter()]

        def progress(what):
            now = time.perf_counter()
            fits.append((what, now - last[0]))
            last[0] = now
            say(f'row 5 fit {what} done ({now - t0:.0f} s)')
        d = explain.diagnose(data, mechanisms=candidates, progress=progress)
        total = time.perf_counter() - t0
        tmp.cleanup()
    except Exception as error:  # the finder is in progress: report, do not stop the bench
        return Row(name, None, ours_text=f'failed: {type(error).__name__}: {error}'), {}
    finally:
        predict.simulate_batch = original
    chosen = d.chosen.mechanism.name if d.chosen else None
    cand_s = [s for w, s in fits[1:] if w != 'skipped']
    full_s = (t_read + fits[0][1] + len(LIBRARY) * statistics.mean(cand_s)) if cand_s else total
    ivp_s = counted['trials'] * batch_info['ivp_per_trial_s']
    info = {'conditions': len(data), 'trials': len(trials), 'synthesis_s': t_synth,
            'diagnose_s': total, 'read_s': t_read, 'fits': fits, 'verdict': d.verdict,
            'chosen': chosen,
            'hidden': answer['mechanism'], 'candidates': [m.name for m in candidates],
            'model_batches': counted['calls'], 'model_trials': counted['trials'],
            'full_library_estimate_s': full_s}
    row = Row(f'{name} ({len(trials)} trials; {1 + len(candidates)} fits)', Timing([total]),
              Timing([ivp_s], note='[extrapolated: simulated trials x row 2 per trial; lower '
                                   'bound]'))
    return row, info


# --- report -------------------------------------------------------------------------------------
def table(rows) -> str:
    """Return the main markdown table."""
    head = ('| row | ours | solve_ivp RK45, Python rhs | OpenSim, Millard damping 0.1 '
            '(default) | OpenSim, no fibre damping | flop limit (libm; strict) | '
            'solve_ivp / ours | OpenSim / ours (0.1; 0) | ours / flop limit (libm; strict) |')
    lines = [head, '|' + '---|' * 9]
    for r in rows:
        q = r.ratios()
        ours = r.ours_text or (r.ours.text() if r.ours else 'n/a')
        lines.append(' | '.join([
            f'| {r.name}', ours, r.ivp.text() if r.ivp else '',
            r.osim.text() if r.osim else '', r.osim0.text() if r.osim0 else '',
            f'{fmt_s(r.limit_s)}; {fmt_s(r.limit_strict_s)}' if r.limit_s else '',
            fmt_ratio(q['ivp']) if r.ivp else '',
            f'{fmt_ratio(q["osim"])}; {fmt_ratio(q["osim0"])}' if r.osim else '',
            f'{fmt_ratio(q["limit"])}; {fmt_ratio(q["limit_strict"])}' if r.limit_s else '',
        ]) + ' |')
    return '\n'.join(lines)


def targets(rows, agreement_ok, max_rel) -> tuple[str, list]:
    """Return the targets table and their (name, met) list."""
    batch = {('1 thread' in r.name): r for r in rows if r.name.startswith('2.')}
    out = ['| target (issue 7) | measured | met |', '|---|---|---|']
    verdicts = []

    def add(what, value, ok):
        verdicts.append((what, ok))
        out.append(f'| {what} | {value} | {"met" if ok else "NOT met"} |')
    for one_thread, r in sorted(batch.items()):
        q = r.ratios()
        tag = '1 thread' if one_thread else f'{numba.config.NUMBA_NUM_THREADS} threads'
        if q['ivp'] is not None:
            add(f'48-batch >= {TARGET_IVP:g}x faster than 48 solve_ivp runs ({tag})',
                fmt_ratio(q['ivp']), q['ivp'] >= TARGET_IVP)
        for key, what in (('osim', 'Millard default damping'), ('osim0', 'no fibre damping')):
            if q[key] is not None:
                add(f'48-batch >= {TARGET_OPENSIM:g}x faster than 48 OpenSim runs ({what}, '
                    f'{tag})', fmt_ratio(q[key]), q[key] >= TARGET_OPENSIM)
        if one_thread and q['limit'] is not None:
            add(f'48-batch within {TARGET_LIMIT:g}x of the flop limit (1 thread; exp, pow, '
                'sin at their measured libm time)', fmt_ratio(q['limit']),
                q['limit'] <= TARGET_LIMIT)
            add(f'48-batch within {TARGET_LIMIT:g}x of the flop limit (1 thread; strict: exp, '
                f'pow, sin as {flops.TRANSCENDENTAL_FLOPS} flops each)',
                fmt_ratio(q['limit_strict']), q['limit_strict'] <= TARGET_LIMIT)
    add(f'impact velocities ours vs solve_ivp within {AGREEMENT_REL:.1%}',
        f'max {max_rel:.2e} relative', agreement_ok)
    finder = next((r for r in rows if r.name.startswith('5.') and r.ours is not None), None)
    if finder is not None and 'fits' in finder.name and finder.name.endswith(
            f'{1 + len(LIBRARY)} fits)'):
        secs = finder.ours.median
        add(f'issue 6: 48-condition diagnosis, full library, from the bags, <= '
            f'{TARGET_FINDER_S:g} s', f'{secs:.0f} s', secs <= TARGET_FINDER_S)
    return '\n'.join(out), verdicts


def environment() -> dict:
    """Describe the machine and the versions the numbers were measured with."""
    cpu = ''
    try:
        for line in pathlib.Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                cpu = line.split(':', 1)[1].strip()
                break
    except OSError:
        pass
    try:
        osim_v = importlib.metadata.version('opensim')
    except importlib.metadata.PackageNotFoundError:
        osim_v = 'not installed'
    return {'date': datetime.datetime.now().isoformat(timespec='seconds'),
            'cpu': cpu, 'cores': os.cpu_count(), 'numba_threads': numba.config.NUMBA_NUM_THREADS,
            'load_average': os.getloadavg(), 'python': platform.python_version(),
            'numpy': np.__version__, 'scipy': scipy.__version__, 'numba': numba.__version__,
            'opensim': osim_v}


@dataclasses.dataclass
class BenchResult:
    """Everything one run measured; the report (markdown) and results.json are made from it."""

    rows: list                    # Row, in table order
    agreement: dict               # rows 1 and 1b: ours, solve_ivp (and OpenSim) per trial
    batch: dict                   # row 2's details (counts, solve_ivp differences, ...)
    fit: dict                     # row 3's (empty: not run)
    rig: dict                     # row 4's (empty: not run)
    diagnosis: dict               # row 5's (empty: not run)
    rates: dict                   # the machine's flop and transcendental rates
    env_start: dict               # ``environment()`` at the start and at the end
    env_end: dict
    rhs_diff: float               # Python rhs vs numba rhs, largest relative difference
    quick: bool
    fit_evaluations: int          # the fit's budget
    opensim: bool                 # OpenSim baselines measured
    closer_tendon_strains: tuple | None = None   # (f_ref [N], Millard's, ours) with OpenSim
    targets_text: str = ''
    verdicts: list = dataclasses.field(default_factory=list)   # (target, met)
    max_rel: float = math.nan     # largest relative impact-velocity difference vs solve_ivp

    @property
    def agreement_ok(self) -> bool:
        """Tell whether ours agrees with solve_ivp within AGREEMENT_REL."""
        return self.max_rel <= AGREEMENT_REL

    def judge(self) -> None:
        """Fill the agreement verdict and the targets table from the rows."""
        rel = self.batch['ivp_relative_difference']
        max_rel = max(abs(v) for v in rel.values())
        for a in self.agreement.values():
            r1 = a['solve_ivp']['impact_velocity_m_s'] / a['ours']['impact_velocity_m_s'] - 1.0
            max_rel = max(max_rel, abs(r1))
        self.max_rel = max_rel
        self.targets_text, self.verdicts = targets(self.rows, self.agreement_ok, max_rel)

    def to_json(self) -> dict:
        """Return the record written to results.json."""
        return {'environment': [self.env_start, self.env_end], 'rates': self.rates,
                'agreement': self.agreement, 'batch': self.batch, 'fit': self.fit,
                'rig': self.rig, 'diagnosis': self.diagnosis,
                'rhs_max_relative_difference': self.rhs_diff, 'targets': self.verdicts,
                'rows': [{'name': r.name, 'ours_s': r.ours.median if r.ours else None,
                          'ours_text': r.ours_text,
                          'solve_ivp_s': r.ivp.median if r.ivp else None,
                          'opensim_s': r.osim.median if r.osim else None,
                          'opensim_no_damping_s': r.osim0.median if r.osim0 else None,
                          'flop_limit_s': r.limit_s, 'flop_limit_strict_s': r.limit_strict_s,
                          'ratios': r.ratios()} for r in self.rows]}


def _arguments(argv):
    ap = argparse.ArgumentParser(description=__doc__.strip().split('\n')[0])
    ap.add_argument('--repeats', type=int, default=5, help='repeats of the fast timings')
    ap.add_argument('--quick', action='store_true',
                    help='a smoke run: few repeats, subsets, a short fit, no finder')
    ap.add_argument('--fit-evaluations', type=int, default=FIT_EVALUATIONS)
    ap.add_argument('--rig-repeats', type=int, default=3)
    ap.add_argument('--soak-seconds', type=float, default=600.0,
                    help='wall seconds of the rig soak row (quick: 30)')
    ap.add_argument('--diagnosis-decoys', type=int, default=DECOYS,
                    help='candidate mechanisms besides the hidden one (default: all; -1: skip '
                         'row 5)')
    args = ap.parse_args(argv)
    n = len(model.experiment_grid())
    args.ivp_subset = list(range(n))
    args.count_subset = list(range(n))
    args.osim0_subset = list(range(0, n, 4))
    if args.quick:
        args.repeats = min(args.repeats, 2)
        args.ivp_subset = list(range(0, n, 8))
        args.count_subset = list(range(0, n, 8))
        args.osim0_subset = list(range(0, n, 24))
        args.fit_evaluations = min(args.fit_evaluations, 10)
        args.rig_repeats = 1
        args.soak_seconds = min(args.soak_seconds, 30.0)
        args.diagnosis_decoys = -1
    return args


def _opensim():
    """Return the OpenSim baseline module, or None when OpenSim is not installed."""
    try:
        import opensim_jaw  # local: OpenSim is an optional, heavy baseline (requirements.txt)
    except ImportError as error:
        say(f'OpenSim not available ({error}); run `make bench` to install it')
        return None
    return opensim_jaw


def measure(args, env0: dict, rhs_diff: float) -> BenchResult:
    """Run every row and return what they measured (the targets judged)."""
    grid = model.experiment_grid()
    osim_mod = _opensim()
    say('machine rates')
    rates = flops.machine_rates()
    p = model.defaults()
    rows, agreement = one_trial_rows(args, p, osim_mod, rates)
    brows, binfo = batch_rows(args, p, osim_mod, rates, grid)
    rows += brows
    frow, finfo = fit_row(args, grid, brows[0])
    rows.append(frow)
    rrows, rinfo = rig_rows(args)
    rows += rrows
    drow, dinfo = diagnosis_row(args, binfo)
    rows.append(drow)
    strains = None
    if osim_mod is not None:
        f_ref = 100.0 + float(model.defaults()[INDEX['opener_force']])
        strains = (f_ref, *osim_mod.closer_tendon_strains(model.defaults(), f_ref))
    result = BenchResult(rows, agreement, binfo, finfo, rinfo, dinfo, rates, env0,
                         environment(), rhs_diff, args.quick, args.fit_evaluations,
                         osim_mod is not None, strains)
    result.judge()
    return result


def main(argv=None) -> int:
    args = _arguments(argv)
    grid = model.experiment_grid()
    env0 = environment()
    say(f'machine: {env0["cpu"]}, {env0["cores"]} cores, load {env0["load_average"]}')
    say('compiling / loading the numba kernels')
    model.simulate(grid[0])
    model.simulate_batch(grid[:2])

    say('check: Python rhs == numba rhs at random states')
    rhs_diff = python_rhs.max_relative_difference(n_states=200 if args.quick else 400)
    if not rhs_diff <= RHS_TOLERANCE:
        say(f'FAILED: python_rhs differs from model.dynamics.rhs by {rhs_diff:.3g} (relative; '
            f'allowed {RHS_TOLERANCE:g}): the baselines would not integrate our equations')
        return 1
    try:
        result = measure(args, env0, rhs_diff)
    except CheckFailed as error:
        say(f'FAILED: {error}')
        return 1
    report = render(result)
    OUT_DIR.mkdir(exist_ok=True)
    (OUT_DIR / 'results.md').write_text(report)
    (OUT_DIR / 'results.json').write_text(json.dumps(result.to_json(), indent=2,
                                                     default=str) + '\n')
    print()
    print(report)
    say(f'written {OUT_DIR / "results.md"}')
    return 0 if result.agreement_ok else 1


# --- the report, one function per section ----------------------------------------------
def render(r: BenchResult) -> str:
    """Return the whole report as markdown."""
    parts = [_header(r), table(r.rows) + '\n', '## Targets\n', r.targets_text + '\n',
             '## Results agreement\n', *_agreement(r), AGREEMENT_NOTE,
             '## What the rows measure\n', *_ours_and_baselines(r), _flop_limit(r)]
    parts += [text for text in (_fit(r), _rig(r), _diagnosis(r)) if text]
    parts.append('')
    return '\n'.join(parts) + '\n'


def _header(r: BenchResult) -> str:
    e0, e1 = r.env_start, r.env_end
    return ('# Benchmark results (bench/run.py)\n\n'
            f'Measured {e0["date"]} on {e0["cpu"]} ({e0["cores"]} cores, shared: load '
            f'average {e0["load_average"][0]:.2f} at the start, {e1["load_average"][0]:.2f} '
            f'at the end), Python {e0["python"]}, numpy {e0["numpy"]}, scipy '
            f'{e0["scipy"]}, numba {e0["numba"]} ({e0["numba_threads"]} threads by '
            f'default), OpenSim {e0["opensim"]}.  Times: median of N repeats (range in '
            'brackets); "[... x k]" marks a subset extrapolated to all 48 conditions.'
            + ('  QUICK RUN (smoke test): subsets and few repeats.' if r.quick else '')
            + '\n')


def _agreement(r: BenchResult) -> list:
    """The agreement section: rhs check, solve_ivp differences, the per-trial table."""
    rel = r.batch['ivp_relative_difference']
    out = [f'Python rhs vs numba rhs at {2 * 5 * (200 if r.quick else 400)} random states:'
           f' largest relative difference {r.rhs_diff:.1e} (required <= '
           f'{RHS_TOLERANCE:g}).\n',
           f'Impact velocity, ours vs solve_ivp RK45 (rtol {ivp_baseline.RTOL:g}, atol '
           f'1e-9 m / 1e-6 m/s) on {len(rel)} of the 48 conditions: largest relative '
           f'difference {max(abs(v) for v in rel.values()):.2e} (required <= '
           f'{AGREEMENT_REL:g}).  Whose error that is: the three largest again with RK45 '
           f'at rtol 1e-9 (atol 1e-3 x the above): '
           + '; '.join(f'{k} {v["rk45_rtol_1e-6"]:+.1e} -> {v["rk45_rtol_1e-9"]:+.1e}'
                       for k, v in r.batch['ivp_tight'].items())
           + ' (ours vs RK45): ' + whose(r.batch['ivp_tight']) + '.\n',
           '| trial | simulated | ours: impact time, velocity | solve_ivp RK45 | '
           'OpenSim, Millard damping 0.1 | OpenSim, no fibre damping |',
           '|---|---|---|---|---|---|']
    for label, a in r.agreement.items():
        o, s = a['ours'], a['solve_ivp']
        out.append(f'| {label} | {a["simulated_s"] * 1e3:.2f} ms | '
                   f'{o["impact_time_s"] * 1e3:.4f} ms, {o["impact_velocity_m_s"]:.6f} m/s | '
                   f'{s["impact_time_s"] * 1e3:.4f} ms, {s["impact_velocity_m_s"]:.6f} m/s '
                   f'({s["impact_velocity_m_s"] / o["impact_velocity_m_s"] - 1.0:+.1e}) | '
                   f'{_opensim_cell(r, label, a, "osim")} | '
                   f'{_opensim_cell(r, label, a, "osim0")} |')
    out.append('')
    if r.closer_tendon_strains is not None:
        f_ref, e_os, e_ours = r.closer_tendon_strains
        out.append(f'The closer tendon at the reference bite ({f_ref:.0f} N): Millard\'s curve '
                   f'{e_os:.2%} strain, our sheet {e_ours:.2%} (Millard\'s tendon is much '
                   'stiffer at low force, so its recoil after the release is shorter).  '
                   f'{r.batch.get("osim_minimum_activation", 0)} of 48 conditions need less '
                   'closer force than Millard\'s passive fibre force gives at our static '
                   'lengths: their closers sit at Millard\'s minimum activation and the bite '
                   'that holds the jaw is larger than Fstart.\n')
    return out


def _opensim_cell(r: BenchResult, label: str, a: dict, key: str) -> str:
    """One OpenSim cell of the agreement table (``key`` 'osim' or 'osim0')."""
    o = a['ours']
    run = a['opensim_free_jaw'].get(key)
    if not run:
        return 'free jaw only (1b)' if r.opensim else 'not run'
    if not math.isfinite(run['impact_velocity_m_s']):
        return (f'does not reach 8 mm in 55 ms (peak {run["peak_velocity_m_s"]:.3f} '
                'm/s)')
    dv = run['impact_velocity_m_s'] / o['impact_velocity_m_s'] - 1.0 \
        if 'free' in label else math.nan
    txt = (f'{run["impact_time_s"] * 1e3:.3f} ms, {run["impact_velocity_m_s"]:.4f} m/s '
           f'at 8 mm')
    return txt + (f' ({dv:+.1%} vs ours)' if math.isfinite(dv) else ' (free jaw)')


def _ours_and_baselines(r: BenchResult) -> list:
    """How ours, solve_ivp and OpenSim were run."""
    rel = r.batch['ivp_relative_difference']
    a1 = next(iter(r.agreement.values()))
    v1 = a1['ours']['impact_velocity_m_s']
    out = [
        f'* Ours: `model.simulate` / `model.simulate_batch` as shipped (numba, fixed-step '
        f'Radau IIA, one 0.1 ms internal step per output row as the paper integrated; '
        f'simplified Newton with the Jacobian kept between steps), `after_impact_s=0`; "default '
        f'threads" is numba\'s prange over {r.env_start["numba_threads"]} threads, "1 thread" '
        f'the same call with `numba.set_num_threads(1)`: the like-for-like comparison with the '
        f'single-threaded baselines and the single-core flop limit.',
        f'* solve_ivp: `bench/ivp_baseline.py`, RK45, rtol {ivp_baseline.RTOL:g}, atol 1e-9 m '
        f'and 1e-6 m/s, `t_eval` every 0.1 ms, a terminal event at the end stop; rhs '
        f'`bench/python_rhs.py` (plain Python, checked equal to ours); '
        f'{r.batch["ivp_nfev"] / max(len(rel), 1):.0f} rhs evaluations per trial on average.  '
        f'RK45 is limited by stability more than by accuracy here (the microsecond modes of '
        f'the internal masses, see model/integrator.py): at scipy\'s default tolerances '
        f'(rtol 1e-3, atol 1e-6) trial 1 takes {a1["solve_ivp_default_tolerances"]["nfev"]} '
        f'evaluations instead of {a1["solve_ivp"]["nfev"]}, with an impact velocity '
        f'{a1["solve_ivp_default_tolerances"]["impact_velocity_m_s"] / v1 - 1.0:+.1e} off '
        f'ours.']
    if r.opensim:
        out.append(
            '* OpenSim: `bench/opensim_jaw.py`, timed are `initSystem`, the muscle '
            'equilibrium and `Manager.integrate` over the same simulated duration as our '
            'trial of that condition (static phase included); building the model and '
            'searching the activations are not timed.  The OpenSim model is the free jaw '
            '(no lower bar, no device): for rows 1 and 2 it integrates the same simulated '
            'time, not the same motion.')
    return out


def _flop_limit(r: BenchResult) -> str:
    c, k, rates = r.batch['counts'], r.batch['count_scale'], r.rates
    n_trials = len(r.batch['durations_s'])
    released, held = flops.RHS_COST['released'], flops.RHS_COST['held']
    return (
        f'* Flop limit: `bench/flops.py`.  rhs cost by inspection: released '
        f'{released.flops} flops + {released.exp} exp + {released.pow} pow + {released.sin} '
        f'sin, held {held.flops} flops + {held.exp} exp + {held.pow} pow.  Counting run (the '
        f'same integrator with a counting rhs, same impact velocities) on '
        f'{round(n_trials / k)} of {n_trials} '
        f'conditions: {c["rhs_released"]} released + {c["rhs_held"]} held rhs evaluations, '
        f'{c["evaluate_released"]} + {c["evaluate_held"]} output rows (released + held), '
        f'{c["radau_steps"]} Radau steps, {c["jacobians"]} Jacobians, '
        f'{c["newton_iterations"]} Newton iterations '
        f'({(c["rhs_released"] + c["rhs_held"]) / c["radau_steps"]:.1f} rhs '
        f'per step).  Rates measured now, single core: BLAS dot '
        f'{rates["dot_flop_per_s"] / 1e9:.1f} Gflop/s, numba multiply-add loop '
        f'{rates["muladd_flop_per_s"] / 1e9:.1f} Gflop/s (the limit uses the faster), one '
        f'dependent multiply-add chain {rates["scalar_flop_per_s"] / 1e9:.2f} Gflop/s; exp '
        f'{rates["exp_s"] * 1e9:.1f} ns, pow {rates["pow_s"] * 1e9:.1f} ns, sin '
        f'{rates["sin_s"] * 1e9:.1f} ns per call (numpy\'s vectorized exp is no faster '
        f'here).  The "libm" limit charges each exp, pow and sin its measured time, the '
        f'"strict" one {flops.TRANSCENDENTAL_FLOPS} flops at the flop rate (a vectorized '
        f'polynomial); which of the two is "the" limit decides the flop-limit target.  '
        f'Not in either limit: the integrator\'s own '
        f'linear algebra (~{flops.LINEAR_ALGEBRA_FLOPS["per_lu"]} flops per 16 x 16 LU, one '
        f'per Jacobian, ~{flops.LINEAR_ALGEBRA_FLOPS["per_newton"]} per Newton iteration).')


def _fit(r: BenchResult) -> str:
    f = r.fit
    if not f:
        return ''
    return (
        f'* Fit: Nelder-Mead (adaptive) in the logit-mapped bounds '
        f'(`fitting.bounded`) of the paper\'s {len(f["parameters"])} tuned parameters '
        f'({", ".join(f["parameters"])}), started 15 % above the registry values, '
        f'to a synthetic target the model made with the registry values: per condition '
        f'the impact time (in 0.01 ms) and velocity (in mm/s) and the bite force every '
        f'0.5 ms to 5 ms after release (in 0.1 N), summed squares.  A fixed budget of '
        f'{r.fit_evaluations} evaluations (each one 48-condition batch): '
        f'{f["evaluations"]} evaluations in {f["total_s"]:.1f} s = '
        f'{f["evaluations_per_s"]:.2f} evaluations/s (median evaluation '
        f'{fmt_s(f["median_evaluation_s"])}); cost {f["cost_start"]:.4g} -> '
        f'{f["cost_end"]:.4g} (not converged: it is a speed measurement).  The '
        f'baselines\' fit times are their row-2 times x evaluations (not run).')


def _rig(r: BenchResult) -> str:
    if not r.rig:
        return ''
    return (
        '* Rig: measured with the rig\'s own `bench/rig_realtime.py` (its `_rig_once`): '
        'the rig process with `initial_force:=100 auto_trigger:=true realtime:=false '
        'sample_rate_hz:=10000.0`, recording a bag to bench/out/ (deleted after) or '
        'with `bag_path:=none` (DDS on localhost); one trial: the subject loads at '
        '500 N/s to 100 N, auto-trigger release, unloading, 10 ms after the impact; wall '
        'time from the simulator\'s "starting" to its "last trial done" log line '
        '(process start and DDS discovery not counted), simulated time = last sample x '
        '0.1 ms.  The in-process row is `rig.lockstep.run_offline` of the same blocks.  '
        'RTF = simulated s per wall s; the rig\'s own goal (rig_realtime.py) is >= 1.'
        + (f'  Errors: {r.rig["errors"]}' if r.rig.get('errors') else ''))


def _diagnosis(r: BenchResult) -> str:
    d = r.diagnosis
    if not d:
        return ''
    fits = ', '.join(f'{w} {s:.0f} s' for w, s in d['fits'])
    full = len(d['candidates']) == len(LIBRARY)
    return (
        f'* Mismatch finder: `diagnosis.synth.synthesize("{d["hidden"]}", seed=3, '
        f'magnitude=0.6)` on the 48 grid conditions x 3 subjects x 3 repeats '
        f'({d["trials"]} trials) written as bags (synthesis and writing '
        f'{d["synthesis_s"]:.1f} s, not timed); timed is what `diagnose DIR` does: '
        f'reading the bags and grouping them ({d["read_s"]:.1f} s), then '
        f'`explain.diagnose` with '
        + ('the full library' if full else
           f'the hidden mechanism and {len(d["candidates"]) - 1} decoys')
        + f' ({", ".join(d["candidates"])}) as candidates, default budget: verdict '
        f'{d["verdict"]}, chosen {d["chosen"]} (hidden: {d["hidden"]}).  '
        f'Fits: {fits}.  {d["model_batches"]} model batches, '
        f'{d["model_trials"]} simulated trials (one per condition and evaluation: '
        f'the fit is to condition means).'
        + ('' if full else
           f'  All {len(LIBRARY)} mechanisms as candidates would take about '
           f'{d["full_library_estimate_s"]:.0f} s here.'))


def whose(tight: dict) -> str:
    """Say whether tightening RK45 removes the difference (then it was RK45's error)."""
    if all(abs(v['rk45_rtol_1e-9']) < 0.2 * abs(v['rk45_rtol_1e-6']) for v in tight.values()):
        return 'the difference is mostly RK45\'s error at rtol 1e-6'
    return 'tightening RK45 does not remove it: it is (also) ours'


AGREEMENT_NOTE = """\
Why OpenSim differs (free jaw, 8 mm): the OpenSim model shares masses, maximal forces,
optimal fibre lengths, tendon slack lengths, tendon strain at Fmax, the static forces and our
recruitment-dependent Vmax, but not the muscle model.  Millard's equilibrium muscle has no
internal mass (ours: 20 g and 5 g between fibres and sheet), Millard's curves replace Otten's
force-length, our passive exponential, our tendinous-sheet exponential (see the strains
above) and our Hill/eccentric force-velocity (Millard's Bezier curve; its isometric slope
and eccentric asymptote are set to ours), and there is no sheet damping
and no tooth suspension (the bite is an external force removed at the release).  Millard's
default fibre damping (0.1) is a large force at these low activations (about 0.1 Fmax at
Vmax against a 100 N bite) and brakes the jaw; without it the fibre velocity comes from
inverting the force-velocity curve, which is stiff for the integrator (hence the slower
column).  So the OpenSim numbers are a timing baseline of comparable dynamics, not a check of
our physics; the check is solve_ivp, which integrates the same equations.
"""


if __name__ == '__main__':
    sys.exit(main())
