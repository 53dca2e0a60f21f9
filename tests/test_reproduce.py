"""The `reproduce` executable: every claim id present, computed, and judged consistently."""

import json
import subprocess
import sys

import pytest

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


def test_pass_follows_from_model_paper_and_tolerance(report):
    _, rows, _ = report
    for r in rows:
        if r['id'] in ('R7a', 'R7b', 'R15a'):     # range claims: both ends are judged
            continue
        ok = r['model'] is not None and abs(r['model'] - r['paper']) <= r['tolerance'] + 1e-9
        assert r['pass'] == ok, r['id']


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
