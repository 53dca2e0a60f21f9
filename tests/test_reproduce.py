"""The `reproduce` executable: every claim id present, computed, and judged consistently."""

import json
import subprocess
import sys

import pytest

from jaw_sim_pkg.reproduce.claims import Claim

IDS = (['R1a', 'R1b', 'R2'] + [f'R3{c}' for c in 'abcdef'] + ['R4a', 'R4b', 'R4c', 'R5']
       + [f'R6{c}' for c in 'abcd'] + ['R7a', 'R7b', 'R8', 'R9a', 'R9b', 'R10']
       + [f'R11{c}' for c in 'abc'] + [f'R12{c}' for c in 'abcde'] + [f'R13{c}' for c in 'abc']
       + [f'R14{c}' for c in 'abc'] + ['R15a', 'R15b'] + [f'R16{c}' for c in 'abcd'])


@pytest.fixture(scope='module')
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp('reproduce')
    res = subprocess.run([sys.executable, '-m', 'jaw_sim_pkg.reproduce', '--out-dir', str(out),
                          '--json', str(out / 'table.json')], capture_output=True, text=True,
                         timeout=600)
    assert res.returncode == 0, res.stderr
    return out, json.loads((out / 'table.json').read_text()), res.stdout


def test_every_claim_id_is_in_the_table_once(report):
    _, rows, _ = report
    assert [r['id'] for r in rows] == IDS
    for r in rows:
        assert set(r) >= {'id', 'claim', 'paper', 'model', 'unit', 'tolerance', 'pass'}


def test_a_claim_passes_within_its_tolerance_and_fails_beyond():
    # the judgement at known numbers: |model - paper| <= tolerance, every end of a range claim
    def judged(model, ends=()):
        return Claim('Rx', 'x', 10.0, model, 'N', 2.0, ends=ends).passed

    assert judged(10.0) and judged(12.0) and judged(8.0)
    assert not judged(12.001) and not judged(7.999)
    assert not judged(float('nan')) and not judged(float('inf'))
    assert judged(0.0, ends=((5.0, 6.5), (20.0, 18.5)))
    assert not judged(0.0, ends=((5.0, 6.5), (20.0, 17.5)))     # the upper end is off
    assert not judged(0.0, ends=((5.0, float('nan')), (20.0, 20.0)))


def test_markdown_and_figures_are_written(report):
    out, rows, stdout = report
    md = (out / 'reproduction.md').read_text()
    n_ok = sum(r['pass'] for r in rows)
    assert f'{n_ok} of {len(rows)} claims met.' in md
    for name in ('fig4b', 'fig7', 'fig8', 'fig9'):
        png = out / f'{name}.png'
        assert png.stat().st_size > 10_000
        assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_unwritable_output_folder_gives_one_line_error(tmp_path):
    blocker = tmp_path / 'file'
    blocker.write_text('x')
    res = subprocess.run([sys.executable, '-m', 'jaw_sim_pkg.reproduce', '--out-dir',
                          str(blocker / 'sub'), '--no-figures', '--no-sensitivity'],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 2
    assert 'cannot create output folder' in res.stderr and 'Traceback' not in res.stderr
