"""
Issue 15 (kernel half): where one Radau step of the scalar kernel spends its time.

On the finder's kind of batch (the 48 conditions, registry parameters, two internal steps per
0.1 ms row, a 7 ms hold, 13 ms past each impact) this script

1. counts what the kernel does per trial: output rows, Radau steps, Newton iterations, rhs
   evaluations (stages, Jacobian columns, rows), Jacobians, LU factorizations and solves (a
   run of ``simulate._run``'s Python body around the compiled pieces, as ``bench/flops.py``);
2. times each compiled piece alone on states of a real trajectory (rhs, row, Jacobian,
   Newton matrix with its LU, LU solve) and the whole batch on one thread;
3. prints the step's budget: count x time per piece against the measured batch, the rest
   being the loops' own work and what the pieces cost in place beyond their time alone
   (a rough split: a piece timed alone runs with other caches and branch history);
4. times the Python side of ``simulate_batch`` for a 1300-trial batch: the static bites, the
   output array, the trials built from it;
5. with ``--before COMMIT``: the same batch with the kernel of that commit (its ``model``
   package, extracted with ``git archive`` and imported beside this one) and with this one,
   interleaved in one process, on 1 thread and on all, and whether the outputs are the same
   (bit for bit, else the largest difference relative to each channel's scale).

``python bench/kernel_profile.py [--before COMMIT]`` (a minute or two on one core, after the
kernels' compile; an old commit's kernel compiles once, about a minute).
Times are medians of ``--repeats`` runs; ratios, not absolute times, carry between machines.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import importlib
import pathlib
import subprocess
import sys
import tempfile
import time

import numba
import numpy as np

from jaw_sim_pkg.model import integrator, layout as L
from jaw_sim_pkg.model.interpreted import interpreted
from jaw_sim_pkg.model.conditions import experiment_grid
from jaw_sim_pkg.model.equilibrium import static_state
from jaw_sim_pkg.model.parameters import defaults

sim = importlib.import_module('jaw_sim_pkg.model.simulate')

BATCH = dict(static_s=0.007, after_impact_s=0.013, t_max_s=0.05, n_sub=2)
STATE_CHANNELS = [L.CH[c] for c in (
    'mandible_position_m', 'mandible_velocity_m_s', 'lower_bar_position_m',
    'lower_bar_velocity_m_s', 'closer_fibre_length_m', 'closer_fibre_velocity_m_s',
    'opener_fibre_length_m', 'opener_fibre_velocity_m_s')]


@dataclasses.dataclass
class Counts:
    """What the kernel did, summed over the trials."""

    rows: int = 0
    steps: int = 0
    newton: int = 0
    rhs_stage: int = 0
    rhs_jacobian: int = 0
    jacobians: int = 0
    lu_factor: int = 0
    lu_solve: int = 0


@contextlib.contextmanager
def _counting(c: Counts):
    """Run the kernel from its Python bodies (``model.interpreted``), its pieces counted."""
    in_jac = [False]

    def f(f_c):
        def counted(t, y, p, aux, dy, obs, tmp):
            if in_jac[0]:
                c.rhs_jacobian += 1
            else:
                c.rhs_stage += 1
            f_c(t, y, p, aux, dy, obs, tmp)
        return counted

    def jacobian(jac_py):
        def counted(t, y, p, aux, ws):
            c.jacobians += 1
            in_jac[0] = True
            jac_py(t, y, p, aux, ws)
            in_jac[0] = False
        return counted

    def counter(field):
        def wrap(piece):
            def counted(*a):
                setattr(c, field, getattr(c, field) + 1)
                return piece(*a)
            return counted
        return wrap

    try:
        with interpreted({'f': f, 'jacobian': jacobian, 'radau_step': counter('steps'),
                          '_newton_matrix': counter('lu_factor'),
                          '_lu_solve': counter('lu_solve'), 'record': counter('rows')}):
            yield c
    finally:
        c.newton = c.lu_solve


def setup(conditions, p):
    """Y, AUX, OUT, SUM of a batch, as ``simulate_batch`` builds them."""
    nb = len(conditions)
    Y = np.empty((nb, L.N_STATE))
    AUX = np.empty((nb, L.N_AUX))
    for b, c in enumerate(conditions):
        Y[b], AUX[b] = static_state(p, c)
    rows = sim._n_rows(BATCH['static_s'], BATCH['t_max_s'], sim.DT_S)
    return Y, AUX, np.empty((nb, rows, L.N_CHANNELS)), np.zeros((nb, 4))


def _args(kw):
    return (sim.DT_S, kw['n_sub'], int(round(kw['static_s'] / sim.DT_S)), kw['after_impact_s'],
            kw['t_max_s'])


def count(conditions, p) -> Counts:
    """Counts of the batch (the Python body of ``_run``, the compiled rhs and LU)."""
    Y, AUX, OUT, SUM = setup(conditions, p)
    c = Counts()
    with _counting(c):
        for b in range(len(conditions)):
            sim._run.py_func(p, AUX[b], Y[b], *_args(BATCH), OUT[b], SUM[b])
    return c


# --- the pieces, compiled, in loops over states of a trajectory ------------------------------
@numba.njit(nogil=True)
def _time_rhs(ts, ys, p, aux, reps):
    ws = integrator.workspace(ys.shape[1])
    for _ in range(reps):
        for k in range(ys.shape[0]):
            integrator.f(ts[k], ys[k], p, aux, ws.f1, ws.obs, ws.tmp)
    return ws.f1[0]


@numba.njit(nogil=True)
def _time_record(ts, ys, p, aux, reps, out):
    ws = integrator.workspace(ys.shape[1])
    for _ in range(reps):
        for k in range(ys.shape[0]):
            integrator.record(ts[k], ys[k], p, aux, ws, out[k])
    return out[0, 0]


@numba.njit(nogil=True)
def _time_jacobian(ts, ys, p, aux, reps):
    ws = integrator.workspace(ys.shape[1])
    for _ in range(reps):
        for k in range(ys.shape[0]):
            ws.flags[4] = np.nan
            integrator.jacobian(ts[k], ys[k], p, aux, ws)
    return ws.jac[0, 0]


@numba.njit(nogil=True)
def _jacobians(ts, ys, p, aux):
    ws = integrator.workspace(ys.shape[1])
    out = np.empty((ys.shape[0], ys.shape[1], ys.shape[1]))
    for k in range(ys.shape[0]):
        ws.flags[4] = np.nan
        integrator.jacobian(ts[k], ys[k], p, aux, ws)
        out[k] = ws.jac
    return out


@numba.njit(nogil=True)
def _time_newton_matrix(jacs, h, reps):
    n = jacs.shape[1]
    m = np.empty((2 * n, 2 * n))
    piv = np.empty(2 * n, dtype=np.int64)
    for _ in range(reps):
        for k in range(jacs.shape[0]):
            integrator._newton_matrix(h, jacs[k], m, piv)
    return m[0, 0]


@numba.njit(nogil=True)
def _time_lu_solve(jacs, h, reps):
    n = jacs.shape[1]
    k_n = jacs.shape[0]
    lus = np.empty((k_n, 2 * n, 2 * n))
    pivs = np.empty((k_n, 2 * n), dtype=np.int64)
    for k in range(k_n):
        integrator._newton_matrix(h, jacs[k], lus[k], pivs[k])
    g = np.ones(2 * n)
    for k in range(k_n):            # one factorization at a time, as a step's iterations
        for _ in range(reps):
            integrator._lu_solve(lus[k], pivs[k], g)
    return g[0]


def _median_time(fn, repeats):
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return float(np.median(out))


def piece_times(p, repeats) -> dict:
    """Seconds per call of each piece, on the released rows of a mid-grid trial."""
    cond = experiment_grid()[19]                # F60, MO 30.5, TD 2.4
    Y, AUX, OUT, SUM = setup([cond], p)
    aux = AUX[0].copy()
    sim._run(p, AUX[0], Y[0].copy(), *_args(BATCH), OUT[0], SUM[0])
    rows = OUT[0, :int(SUM[0, 0])]
    rel = rows[rows[:, 0] > 0.0]
    ts, ys = np.ascontiguousarray(rel[:, 0]), np.ascontiguousarray(rel[:, STATE_CHANNELS])
    aux[L.RELEASED] = 1.0
    h = sim.DT_S / BATCH['n_sub']
    jacs = _jacobians(ts, ys, p, aux)
    n = len(ts)
    reps = 20
    out = np.empty((n, L.N_CHANNELS))
    calls = {'rhs': lambda: _time_rhs(ts, ys, p, aux, reps),
             'record': lambda: _time_record(ts, ys, p, aux, reps, out),
             'jacobian': lambda: _time_jacobian(ts, ys, p, aux, reps),
             'newton_matrix_lu': lambda: _time_newton_matrix(jacs, h, reps),
             'lu_solve': lambda: _time_lu_solve(jacs, h, reps)}
    for fn in calls.values():
        fn()
    return {k: _median_time(fn, repeats) / (reps * n) for k, fn in calls.items()}


def batch_time(conditions, p, repeats, run=None) -> float:
    """Median seconds of the compiled batch on one thread (``_run`` trial by trial)."""
    run = sim._run if run is None else run
    Y, AUX, OUT, SUM = setup(conditions, p)

    def once():
        for b in range(len(conditions)):
            run(p, AUX[b].copy(), Y[b].copy(), *_args(BATCH), OUT[b], SUM[b])
    once()
    return _median_time(once, repeats)


def python_side(n_trials, p, repeats) -> dict:
    """Seconds per trial of ``simulate_batch``'s Python work around the kernel."""
    grid = experiment_grid()
    conds = [grid[i % len(grid)] for i in range(n_trials)]
    rows = sim._n_rows(BATCH['static_s'], BATCH['t_max_s'], sim.DT_S)
    P = np.array(np.broadcast_to(p, (n_trials, p.shape[-1])))
    Y = np.empty((n_trials, L.N_STATE))
    AUX = np.empty((n_trials, L.N_AUX))

    def statics():
        for b, c in enumerate(conds):
            Y[b], AUX[b, :L.N_AUX] = static_state(P[b], c)

    def out_array():
        o = np.empty((n_trials, rows, L.N_CHANNELS))
        o[:, :300] = 0.0           # the rows a trial writes (~300 of them)
        return o
    OUT = out_array()
    SUM = np.tile([300.0, 0.01, 1.0, 1.0], (n_trials, 1))

    def trials(copy):
        return [sim.SimulatedTrial(c, OUT[b, :int(SUM[b, 0])].copy() if copy else
                                   OUT[b, :int(SUM[b, 0])], float(SUM[b, 1]),
                                   float(SUM[b, 2]), bool(SUM[b, 3] > 0.5), (0.5, 0.1))
                for b, c in enumerate(conds)]
    # simulate_batch gives views of its output array (it copied each trial's rows before)
    return {k: _median_time(fn, repeats) / n_trials
            for k, fn in (('static_state', statics), ('output_array', out_array),
                          ('trials as copies', lambda: trials(True)),
                          ('trials as views', lambda: trials(False)))}


def report(c: Counts, n_trials: int, t: dict, batch_s: float) -> str:
    per_trial = batch_s / n_trials
    lines = [f'per trial: {c.rows / n_trials:.0f} rows, {c.steps / n_trials:.0f} Radau steps, '
             f'{c.newton / c.steps:.2f} Newton iterations per step, '
             f'{(c.rhs_stage + c.rhs_jacobian + c.rows) / c.steps:.2f} rhs per step '
             f'({c.rhs_stage / c.steps:.2f} stages, {c.rhs_jacobian / c.steps:.2f} Jacobian, '
             f'{c.rows / c.steps:.2f} rows), Jacobian every {c.steps / c.jacobians:.2f} steps, '
             f'LU every {c.steps / c.lu_factor:.2f} steps',
             f'batch on 1 thread: {per_trial * 1e3:.3f} ms per trial, '
             f'{batch_s / c.steps * 1e6:.2f} us per step',
             'piece             us/call  calls/step  us/step  share of the step']
    jac_rhs = c.rhs_jacobian / c.jacobians
    budget = [('rhs (stages)', t['rhs'], c.rhs_stage),
              ('jacobian (all)', t['jacobian'], c.jacobians),
              ('  of which rhs', t['rhs'] * jac_rhs, c.jacobians),
              ('newton matrix+LU', t['newton_matrix_lu'], c.lu_factor),
              ('lu solve', t['lu_solve'], c.lu_solve),
              ('row (record)', t['record'], c.rows)]
    step = batch_s / c.steps
    known = 0.0
    for name, sec, n in budget:
        us = sec * n / c.steps
        if not name.startswith('  '):
            known += us
        lines.append(f'{name:17s} {sec * 1e6:7.3f}  {n / c.steps:10.3f}  {us * 1e6:7.3f}  '
                     f'{us / step:6.1%}')
    lines.append(f'{"rest (loops)":17s} {"":7s}  {"":10s}  {(step - known) * 1e6:7.3f}  '
                 f'{(step - known) / step:6.1%}')
    return '\n'.join(lines)


def _model_at(commit: str, folder: pathlib.Path):
    """Import the ``model`` package of ``commit`` as ``model_<commit>`` (its own numba cache)."""
    root = pathlib.Path(__file__).resolve().parent.parent
    tar = subprocess.run(['git', '-C', str(root), 'archive', commit,
                          'jaw_sim_pkg/jaw_sim_pkg/model'], check=True, capture_output=True).stdout
    subprocess.run(['tar', '-x', '-C', str(folder)], input=tar, check=True)
    name = f'model_{commit}'
    (folder / 'jaw_sim_pkg' / 'jaw_sim_pkg' / 'model').rename(folder / name)
    sys.path.insert(0, str(folder))
    return importlib.import_module(name + '.simulate')


def _difference(a, b) -> float:
    """0 when the trials are the same bit for bit, else the largest relative difference."""
    worst = 0.0
    for x, y in zip(a, b):
        if x.data.shape != y.data.shape:
            return np.inf
        both = np.isnan(x.data) & np.isnan(y.data)
        if np.array_equal(x.data[~both], y.data[~both]):
            continue
        scale = np.maximum(np.nanmax(np.abs(x.data), axis=0), 1e-12)
        worst = max(worst, float(np.max(np.where(both, 0.0, np.abs(x.data - y.data)) / scale)))
    return worst


def before_after(commit: str, conditions, p, repeats) -> str:
    """Batch times of ``commit``'s kernel and this one, interleaved; their outputs compared."""
    with tempfile.TemporaryDirectory() as tmp:
        old = _model_at(commit, pathlib.Path(tmp))
        lines = []
        for threads in sorted({1, numba.config.NUMBA_NUM_THREADS}):
            numba.set_num_threads(threads)
            runs = {'before': old.simulate_batch, 'after': sim.simulate_batch}
            out = {k: fn(conditions, p, kernel='scalar', **BATCH) for k, fn in runs.items()}
            times = {k: [] for k in runs}
            cpu = {k: [] for k in runs}
            for _ in range(repeats):
                for k, fn in runs.items():
                    t0, c0 = time.perf_counter(), time.process_time()
                    fn(conditions, p, kernel='scalar', **BATCH)
                    times[k].append(time.perf_counter() - t0)
                    cpu[k].append(time.process_time() - c0)
            med = {k: float(np.median(v)) for k, v in times.items()}
            mcpu = {k: float(np.median(v)) for k, v in cpu.items()}
            lines.append(f'{threads} thread(s): before {med["before"] * 1e3:.1f} ms, after '
                         f'{med["after"] * 1e3:.1f} ms per {len(conditions)}-trial batch '
                         f'(median of {repeats}, interleaved): after/before = '
                         f'{med["after"] / med["before"]:.3f} in wall time, '
                         f'{mcpu["after"] / mcpu["before"]:.3f} in CPU time; outputs: '
                         + ('bit-identical' if _difference(out['before'], out['after']) == 0.0
                            else f'differ by {_difference(out["before"], out["after"]):.2e}'))
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    return '\n'.join(lines)


def flop_limits(c: Counts, n_trials: int) -> dict:
    """Seconds per trial at ``bench/flops.py``'s two limits, for these counts (1 core)."""
    sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
    import flops  # local: a script beside this one, found once bench/ is on sys.path
    # every evaluation here is after the release (the hold is not integrated); the held rows
    # but the first are copies, not evaluations
    counts = flops.Counts(rhs_released=c.rhs_stage + c.rhs_jacobian,
                          evaluate_released=c.rows - n_trials, evaluate_held=n_trials)
    rates = flops.machine_rates()
    return {'libm': flops.limit_s(counts, rates) / n_trials,
            'strict': flops.limit_s(counts, rates, flops.TRANSCENDENTAL_FLOPS) / n_trials}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--repeats', type=int, default=5)
    ap.add_argument('--python-trials', type=int, default=1300)
    ap.add_argument('--before', metavar='COMMIT', help='also time the kernel of this commit')
    ap.add_argument('--only-before', action='store_true', help='skip the profile')
    ap.add_argument('--flops', action='store_true', help="ratios to bench/flops.py's limits")
    a = ap.parse_args(argv)
    p = defaults()
    conds = experiment_grid()
    if a.before:
        print(before_after(a.before, conds, p, a.repeats))
        if a.only_before:
            return 0
    c = count(conds, p)
    t = piece_times(p, a.repeats)
    batch_s = batch_time(conds, p, a.repeats)
    print(report(c, len(conds), t, batch_s))
    if a.flops:
        lim = flop_limits(c, len(conds))
        print('batch on 1 thread against bench/flops.py\'s limits: '
              + ', '.join(f'{batch_s / len(conds) / v:.1f}x the {k} limit'
                          for k, v in lim.items()))
    py = python_side(a.python_trials, p, a.repeats)
    print(f'Python side per trial ({a.python_trials} trials): '
          + ', '.join(f'{k} {v * 1e6:.1f} us' for k, v in py.items())
          + f'; the kernel: {batch_s / len(conds) * 1e6:.0f} us per trial on 1 thread')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
