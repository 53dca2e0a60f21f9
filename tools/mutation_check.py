#!/usr/bin/env python3
"""
Mutation check: plant known bugs in a copy of the tree, one at a time, and run the tests that
should catch each.  A mutant is *caught* when those tests fail, *survived* when they pass.

Not part of ``make test`` (it takes 10-20 min: each mutant of the physics recompiles the
numba kernels).  Run it from the worktree, in the workspace environment:

    source ros2_ws/env.sh && python tools/mutation_check.py            # all mutants
    python tools/mutation_check.py --only margin_6 --only window_10ms   # some
    python tools/mutation_check.py --list

The copy (tracked and untracked-but-not-ignored files) goes to a temporary folder, which is
put first on PYTHONPATH so the tests import the mutated package; numba's cache goes there too
(a cache keyed by the model's sources, so a mutant of the physics compiles afresh).  First the
unmutated copy must pass every test named below, else nothing is judged.  Exit code: 0 when
every mutant is caught, 1 when one survived, 2 on a mutant that no longer applies (its text is
not in the file exactly as many times as stated: update the mutant).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
PKG = 'jaw_sim_pkg/jaw_sim_pkg/'


@dataclasses.dataclass(frozen=True)
class Mutant:
    name: str
    what: str               # the bug, in words
    path: str               # file, relative to the tree
    old: str
    new: str
    tests: tuple            # pytest node ids that should catch it
    count: int = 1          # how many times ``old`` occurs (all are replaced)


PHYS = 'tests/test_physics_independent.py'
MARGINS = ('tests/test_finder_margins.py',
           'tests/test_diagnosis.py::test_two_candidates_explaining_a_misfit_equally_well_'
           'name_neither')

MUTANTS = (
    # --- the bugs the issue planted (first six were caught, the next three survived)
    Mutant('eccentric_flipped', 'eccentric branch of force-velocity bends the wrong way',
           PKG + 'model/fibre.py', '(ecc_asymptote - 1.0) / (1.0 - c * u)',
           '(ecc_asymptote - 1.0) / (1.0 + c * u)', ('tests/test_model_curves.py',)),
    Mutant('damping_doubled', 'tendinous-sheet damping doubled inside the right-hand side',
           PKG + 'model/dynamics.py', "p[_T_DAMP])", "2.0 * p[_T_DAMP])",
           (PHYS + '::test_doubling_the_sheet_damping_moves_the_force_trace_as_stated',
            'tests/test_model_energy.py'), count=2),
    Mutant('release_late', 'the threshold release takes effect one sample late',
           PKG + 'rig/lockstep.py', 'return Command.RELEASE, n\n',
           'return Command.RELEASE, n + 1\n', ('tests/test_rig_core.py',)),
    Mutant('last_message_lost', 'the decoder drops the last message of a bag',
           PKG + 'analysis/bags.py', 'for k, m in enumerate(sc.messages):',
           'for k, m in enumerate(sc.messages[:-1]):',
           ('tests/test_analysis_bags.py', 'tests/test_analysis_trials.py')),
    Mutant('margin_0', 'the finder names the best candidate whatever its margin',
           PKG + 'diagnosis/explain.py', 'MIN_MARGIN_BIC = 10.0', 'MIN_MARGIN_BIC = 0.0',
           MARGINS),
    Mutant('savgol_no_dt', 'the Savitzky-Golay derivative without its time step',
           PKG + 'diagnosis/dataset.py', 'deriv=1, delta=dt_s, ', 'deriv=1, ',
           ('tests/test_smoothing_window.py',)),
    Mutant('damping_10_bound_raised', 'sheet damping 5 -> 10 N s/m, its bounds raised to match',
           PKG + 'model/parameters.py', "_P('tendon_damping', 5.0, 'N s/m', 5.0, 5.0,",
           "_P('tendon_damping', 10.0, 'N s/m', 10.0, 10.0,",
           ('tests/test_parameters.py', PHYS)),
    Mutant('damping_10_quote_too', 'the same, with its quote rewritten to 10 N s/m: the physics '
           'alone must catch it', PKG + 'model/parameters.py',
           "_P('tendon_damping', 5.0, 'N s/m', 5.0, 5.0, 'paper',\n"
           "       '\"We chose a low damping coefficient of the tendinous sheets of 5 N s/m",
           "_P('tendon_damping', 10.0, 'N s/m', 10.0, 10.0, 'paper',\n"
           "       '\"We chose a low damping coefficient of the tendinous sheets of 10 N s/m",
           (PHYS,)),
    Mutant('window_10ms', 'velocity smoothing window 1 ms -> 10 ms (figures, trial tables)',
           PKG + 'analysis/measures.py', 'SMOOTH_WINDOW_S = 1e-3 ', 'SMOOTH_WINDOW_S = 1e-2 ',
           ('tests/test_smoothing_window.py',)),
    Mutant('finder_window_10ms', 'velocity smoothing window 1.1 ms -> 11 ms (finder)',
           PKG + 'diagnosis/dataset.py', 'SMOOTH_WINDOW_S = 1.1e-3 ',
           'SMOOTH_WINDOW_S = 1.1e-2 ', ('tests/test_smoothing_window.py',)),
    Mutant('margin_6', 'the finder\'s BIC margin 10 -> 6', PKG + 'diagnosis/explain.py',
           'MIN_MARGIN_BIC = 10.0', 'MIN_MARGIN_BIC = 6.0', MARGINS),
    # --- more: each should be caught by a test of issue 18
    Mutant('decimation_8', 'sensors sampled every 8th step instead of every 4th at 2.5 kHz',
           PKG + 'rig/lockstep.py', 'sampled = n % self.decimation == 0',
           'sampled = n % (2 * self.decimation) == 0',
           ('tests/test_rig_core.py::test_sample_rate_decimates_sensors',)),
    Mutant('otten_s', 'Otten\'s width s = 0.216 -> 0.226 (value and bounds)',
           PKG + 'model/parameters.py', "_P('fl_s', 0.216, '1', 0.216, 0.216,",
           "_P('fl_s', 0.226, '1', 0.226, 0.226,",
           ('tests/test_model_curves.py', 'tests/test_parameters.py', PHYS)),
    Mutant('passive_offset', 'passive force without its -1 (jumps to scale at the slack)',
           PKG + 'model/fibre.py', 'scale * (math.exp(stiffness * (l_norm - slack)) - 1.0)',
           'scale * math.exp(stiffness * (l_norm - slack))', ('tests/test_model_curves.py',)),
    Mutant('mandible_mass', 'mandible mass 0.230 -> 0.250 kg (value and bounds)',
           PKG + 'model/parameters.py', "_P('mandible_mass', 0.230, 'kg', 0.230, 0.230,",
           "_P('mandible_mass', 0.250, 'kg', 0.250, 0.250,", (PHYS,)),
    Mutant('suspension_stiffer', 'tooth suspension 10 % stiffer in motion than at rest',
           PKG + 'model/tooth_suspension.py', 'f = stiffness_n_m * compression_m',
           'f = 1.1 * stiffness_n_m * compression_m', (PHYS,)),
    Mutant('opener_geometry', 'openers shorten instead of lengthen as the jaw closes',
           PKG + 'model/dynamics.py', 'lo_mtu = aux[L.OPENER_MTU_STATIC] + follow * d',
           'lo_mtu = aux[L.OPENER_MTU_STATIC] - follow * d', (PHYS,)),
    Mutant('band_sd_ddof0', 'condition bands with the population SD (ddof 0)',
           PKG + 'analysis/trials.py', 'sd = np.nanstd(a, axis=0, ddof=1)',
           'sd = np.nanstd(a, axis=0, ddof=0)',
           ('tests/test_analysis_trials.py::test_condition_bands_are_mean_and_sd_over_repeats',)),
    Mutant('claim_strict', 'a claim exactly at its tolerance judged failing',
           PKG + 'reproduce/claims.py', 'return bool(abs(m - self.paper) <= tol)',
           'return bool(abs(m - self.paper) < tol)',
           ('tests/test_reproduce.py::test_a_claim_passes_within_its_tolerance_and_fails_'
            'beyond',)),
    Mutant('domain_shared', 'the per-run ROS domain lock is shared, so two runs can hold it',
           'tests/ros_domain.py', 'fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)',
           'fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)', ('tests/test_ros_domain.py',)),
)


def copy_tree(dest: pathlib.Path) -> None:
    """Copy the tracked and the untracked-but-not-ignored files of the tree to ``dest``."""
    files = subprocess.run(['git', 'ls-files', '-z', '--cached', '--others',
                            '--exclude-standard'], cwd=ROOT, check=True, capture_output=True)
    for rel in files.stdout.decode().split('\0'):
        src = ROOT / rel
        if rel and src.is_file():
            (dest / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / rel)


def run_tests(tree: pathlib.Path, tests, env) -> tuple[int, str, float]:
    """Run pytest on ``tests`` in ``tree``; return (exit code, what failed or passed, s)."""
    t0 = time.monotonic()
    res = subprocess.run([sys.executable, '-m', 'pytest', '-x', '-q', '-p', 'no:cacheprovider',
                          *tests], cwd=tree, env=env, capture_output=True, text=True)
    lines = [ln for ln in res.stdout.splitlines() if ln.strip()]
    failed = [ln.split()[1].split('[')[0] for ln in lines
              if ln.startswith(('FAILED ', 'ERROR ')) and len(ln.split()) > 1]
    said = failed[0] if failed else (lines[-1] if lines else res.stderr.strip()[-200:])
    return res.returncode, said, time.monotonic() - t0


def apply(tree: pathlib.Path, m: Mutant) -> str:
    """Plant ``m`` in ``tree``; return the original text of its file."""
    path = tree / m.path
    text = path.read_text()
    found = text.count(m.old)
    if found != m.count:
        raise SystemExit(f'mutation_check: mutant {m.name}: {m.old!r} occurs {found} times in '
                         f'{m.path}, expected {m.count}; update the mutant')
    path.write_text(text.replace(m.old, m.new))
    return text


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--only', action='append', default=[], help='mutant name (repeatable)')
    ap.add_argument('--list', action='store_true', help='list the mutants and exit')
    ap.add_argument('--keep', action='store_true', help='keep the temporary copy')
    args = ap.parse_args(argv)
    known = {m.name: m for m in MUTANTS}
    if args.list:
        for m in MUTANTS:
            print(f'{m.name:26s} {m.what}  [{m.path}]')
        return 0
    bad = [n for n in args.only if n not in known]
    if bad:
        print(f'mutation_check: unknown mutant {bad[0]!r}; known: {", ".join(known)}',
              file=sys.stderr)
        return 2
    chosen = [known[n] for n in args.only] if args.only else list(MUTANTS)
    tmp = pathlib.Path(tempfile.mkdtemp(prefix='jaw_mutants_'))
    tree = tmp / 'tree'
    copy_tree(tree)
    env = dict(os.environ, XDG_CACHE_HOME=str(tmp / 'cache'),
               PYTHONPATH=f'{tree / "jaw_sim_pkg"}{os.pathsep}{os.environ.get("PYTHONPATH", "")}')
    try:
        where = subprocess.run([sys.executable, '-c', 'import jaw_sim_pkg; print(jaw_sim_pkg.'
                                '__file__)'], env=env, capture_output=True, text=True).stdout
        if not where.startswith(str(tree)):
            print(f'mutation_check: the copy\'s package is not the one imported ({where.strip()})',
                  file=sys.stderr)
            return 2
        for m in chosen:            # every mutant must apply to the tree as it stands
            apply(tree, m)
            (tree / m.path).write_text((ROOT / m.path).read_text())
        tests = sorted({t for m in chosen for t in m.tests})
        rc, last, secs = run_tests(tree, tests, env)
        print(f'unmutated copy: {last} ({secs:.0f} s)')
        if rc != 0:
            print('mutation_check: the unmutated copy fails the tests; nothing judged',
                  file=sys.stderr)
            return 2
        rows = []
        for m in chosen:
            original = apply(tree, m)
            try:
                rc, last, secs = run_tests(tree, m.tests, env)
            finally:
                (tree / m.path).write_text(original)
            verdict = 'survived' if rc == 0 else 'caught' if rc == 1 else f'error (pytest {rc})'
            rows.append((m, verdict, last, secs))
            print(f'{m.name:26s} {verdict:9s} {secs:5.0f} s  {last}', flush=True)
    finally:
        if not args.keep:
            shutil.rmtree(tmp, ignore_errors=True)
    caught = sum(v != 'survived' for _, v, _, _ in rows)
    print(f'\n{caught} of {len(rows)} mutants caught\n')
    print('| mutant | bug | tests run | result (first failing test) |\n|---|---|---|---|')
    for m, verdict, last, _ in rows:
        tests = ', '.join(f'`{t.removeprefix("tests/")}`' for t in m.tests)
        print(f'| `{m.name}` | {m.what} | {tests} | {verdict}'
              + (f': `{last.removeprefix("tests/")}`' if verdict == 'caught' else '') + ' |')
    return 0 if caught == len(rows) else 1


if __name__ == '__main__':
    sys.exit(main())
