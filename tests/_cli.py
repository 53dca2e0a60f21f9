"""
The package's executables run as a user runs them, for the tests of their one-line refusals.

Shared by tests/test_plugin_checks.py and tests/test_plugin_hooks.py: ``diagnose
--list-mechanisms`` over plug-in files, and ``synth`` of a small set with a plug-in that goes
wrong at the synthesized magnitude; and the checks that such a run was refused in one line
(exit 2, no traceback) and left no set behind.
"""

import pathlib
import subprocess

ROOT = pathlib.Path(__file__).resolve().parents[1]


def run(*argv, timeout: float = 300) -> subprocess.CompletedProcess:
    """Run one executable of the package from the repository root; output captured."""
    return subprocess.run([str(a) for a in argv], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT)


def list_mechanisms(*plugin_files) -> subprocess.CompletedProcess:
    """``diagnose --list-mechanisms`` with each file as a ``--mechanism-file``."""
    files = [a for f in plugin_files for a in ('--mechanism-file', f)]
    return run('diagnose', '--list-mechanisms', *files)


def synth_small(mechanism: str, plugin_file, out) -> subprocess.CompletedProcess:
    """``synth`` of the small grid, 1 subject x 2 repeats, seed 1, magnitude 0.95."""
    return run('synth', '--mechanism', mechanism, '--mechanism-file', plugin_file,
               '--seed', '1', '--magnitude', '0.95', '--out', out, '--subjects', '1',
               '--repeats', '2', '--grid', 'small', timeout=600)


def assert_refused_in_one_line(r: subprocess.CompletedProcess, expect: str) -> None:
    """Exit 2 with one line on stderr that says ``expect``, no traceback."""
    assert r.returncode == 2, r.stderr
    assert expect in r.stderr, r.stderr
    assert 'Traceback' not in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr


def assert_no_set_written(out: pathlib.Path) -> None:
    """Nothing of a synthesized set at ``out``: no bags, no answer file beside it."""
    assert not out.exists() or not any(out.iterdir())
    assert not out.with_name(out.name + '.answer.json').exists()
