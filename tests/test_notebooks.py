"""
The notebooks in notebooks/ run (nbclient) on a small bag set, and are committed clean.

Fig. 5 runs on the eight conditions x 1 virtual subject x 2 repeats; Fig. 6 on four of the
conditions (``JAW_FIG6_CONDITIONS``).  Both write what they draw as CSV next to the PNG, so
the test checks numbers, not only that a picture appeared.
"""

import importlib.util
import json
import pathlib
import re

import nbformat
import numpy as np
import pandas as pd
import pytest
from nbclient import NotebookClient

from jaw_sim_pkg import model
from jaw_sim_pkg.tools import experiment

NOTEBOOKS = pathlib.Path(__file__).resolve().parents[1] / 'notebooks'
ARGS = ['--conditions', 'fig5', '--subjects', '1', '--repeats', '2', '--seed', '5',
        '--rig-param', 'ramp_rate=5000', '--quiet']
FIG6 = ('F40_MO24.5_TD1.1', 'F40_MO33.5_TD3.7', 'F100_MO24.5_TD3.7', 'F100_MO33.5_TD1.1')


@pytest.fixture(scope='module')
def bagset(tmp_path_factory):
    """The small Fig. 5 set (shared with the other modules through the session's temp)."""
    out = tmp_path_factory.getbasetemp() / 'fig5_set'
    assert experiment.main(['--out', str(out)] + ARGS) == 0
    return out


def _installer():
    spec = importlib.util.spec_from_file_location('install_kernel',
                                                  NOTEBOOKS / 'install_kernel.py')
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope='module')
def jaw_kernel(tmp_path_factory):
    """The notebooks' own kernel (jaw-rig), installed into a Jupyter path of the test's own."""
    prefix = tmp_path_factory.mktemp('jupyter')
    assert _installer().main(['--prefix', str(prefix)]) == 0
    return prefix / 'share' / 'jupyter'


def _run(name, monkeypatch, env, jupyter_path):
    for k, v in env.items():
        monkeypatch.setenv(k, str(v))
    monkeypatch.setenv('JUPYTER_PATH', str(jupyter_path))
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    # the kernel the notebook names (its metadata), not the client's default "python3"
    NotebookClient(nb, timeout=100, resources={'metadata': {'path': str(NOTEBOOKS)}}).execute()
    return nb


def test_kernel_spec_points_to_this_venv_and_the_notebooks_name_it(jaw_kernel):
    spec = json.loads((jaw_kernel / 'kernels' / 'jaw-rig' / 'kernel.json').read_text())
    assert spec['argv'][1] == str(NOTEBOOKS / 'kernel.sh') and '{connection_file}' in spec['argv']
    assert 'ros2_ws/env.sh' in (NOTEBOOKS / 'kernel.sh').read_text()
    for p in sorted(NOTEBOOKS.glob('*.ipynb')):
        assert nbformat.read(p, as_version=4).metadata.kernelspec.name == 'jaw-rig', p.name


def test_committed_notebooks_have_no_outputs():
    paths = sorted(NOTEBOOKS.glob('*.ipynb'))
    assert {p.name for p in paths} >= {'fig5_traces.ipynb', 'fig6_impact_velocity.ipynb'}
    for p in paths:
        nb = nbformat.read(p, as_version=4)
        for cell in nb.cells:
            if cell.cell_type == 'code':
                assert cell.outputs == [] and cell.execution_count is None, (
                    f'{p.name} holds outputs; run python notebooks/strip_outputs.py')


def test_fig5_notebook(bagset, tmp_path, monkeypatch, jaw_kernel):
    nb = _run('fig5_traces.ipynb', monkeypatch, {'JAW_BAGS': bagset, 'JAW_FIG_DIR': tmp_path},
              jaw_kernel)
    assert (tmp_path / 'fig5.png').stat().st_size > 20_000
    bands = pd.read_csv(tmp_path / 'fig5_bands.csv')
    assert bands['label'].nunique() == 8
    assert set(bands['signal']) == {'force_n', 'velocity_m_s', 'position_m'}
    assert bands.groupby(['label', 'signal'])['n'].max().eq(2).all()
    # the bands hold each condition's known values: the bite force Fstart at the release
    # (threshold trigger, within 1 N), the bar at rest before it (within 5 um), and the bar
    # on its end stop at the travel distance at the end (the rubber cap yields < 0.4 mm)
    for label, one in bands.groupby('label'):
        fstart, travel_mm = (float(x) for x in re.fullmatch(
            r'F([\d.]+)_MO[\d.]+_TD([\d.]+)', label).groups())
        force = one[one['signal'] == 'force_n'].set_index('t_s')['mean']
        pos = one[one['signal'] == 'position_m'].set_index('t_s')['mean']
        assert force[force.index <= 0].iloc[-1] == pytest.approx(fstart, abs=1.0), label
        assert np.all(np.abs(pos[pos.index < 0]) < 5e-6), label
        assert travel_mm * 1e-3 <= pos.max() < travel_mm * 1e-3 + 4e-4, label
    text = ''.join(o.get('text', '') for c in nb.cells for o in c.get('outputs', []))
    assert '16 trials in 16 bags, 8 conditions' in text
    # the paper's numbers for the Fig. 5 conditions, beside the model's at the same time
    points = pd.read_csv(tmp_path / 'fig5_paper_points.csv')
    assert list(points['paper']) == [98.0, 9.0]
    assert set(points['label']) == {'F100_MO33.5_TD3.7'}
    run = model.simulate_batch([model.Condition(100.0, 0.0335, 0.0037)], t_max_s=0.04,
                               after_impact_s=0.0)[0]
    assert np.allclose(points['model'], np.interp(points['t_s'], run.t, run['f_output_n']))


def test_fig6_notebook(bagset, tmp_path, monkeypatch, jaw_kernel):
    _run('fig6_impact_velocity.ipynb', monkeypatch,
         {'JAW_BAGS': bagset, 'JAW_FIG_DIR': tmp_path, 'JAW_FIG6_CONDITIONS': ','.join(FIG6)},
         jaw_kernel)
    assert (tmp_path / 'fig6.png').stat().st_size > 10_000
    per = pd.read_csv(tmp_path / 'fig6.csv')
    assert sorted(per['label']) == sorted(FIG6)
    assert per['n'].eq(2).all()
    sims = model.simulate_batch([model.Condition(r.fstart_n, r.mouth_opening_m, r.travel_m)
                                 for r in per.itertuples()], t_max_s=0.08, after_impact_s=0.0)
    assert np.allclose(per['model_m_s'], [s.impact_velocity_m_s for s in sims])
    # the virtual subjects scatter around the model; the estimate is no plain difference
    assert np.all(np.abs(per['recorded_m_s'] / per['model_m_s'] - 1) < 0.15)
    assert np.all(per['plain_m_s'] > per['recorded_m_s'])
