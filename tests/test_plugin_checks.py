"""
The mechanism contract: every bad plug-in is refused with one line, before any fit starts.

Each case is a plug-in a user could write; the refusal names the file, the mechanism, the
field or hook and what is wrong, and the command line exits with code 2 without a traceback.
The library's mechanisms are held to the same contract when their classes are defined.
"""

import textwrap

import pytest

import _cli as cli
from jaw_sim_pkg.mechanisms import LIBRARY, PluginError, load_plugin
from jaw_sim_pkg.mechanisms.base import registry_parameter
from jaw_sim_pkg.model.parameters import REGISTRY

HEAD = '''
import numpy as np
from jaw_sim_pkg.mechanisms.base import Mechanism, MechanismParameter


class P(Mechanism):
    name = {name!r}
    summary = 'test'
    parameters = (MechanismParameter({par!r}, 'N', {lo}, {hi}, {phys}),)
'''
TABLES = '''
    def tables(self, values, condition, t_s):
        {body}
'''


def _plugin(tmp_path, name='p_test', par='p_force_n', lo=0.0, hi=5.0, phys=(1.0, 2.0),
            body=None, extra=''):
    src = HEAD.format(name=name, par=par, lo=lo, hi=hi, phys=phys) + extra
    if body is not None:
        src += TABLES.format(body=body)
    f = tmp_path / f'{name}.py'
    f.write_text(textwrap.dedent(src))
    return f


CASES = [
    (dict(lo=5.0, hi=1.0, phys=(1.0, 2.0)), 'bounds [5, 1] are inverted'),
    (dict(lo=1.0, hi=1.0, phys=(1.0, 1.0)), 'bounds [1, 1] are inverted, empty'),
    (dict(phys=(1.0, 9.0)), 'physiological range (1, 9) must lie inside the bounds'),
    (dict(name='unloading_reflex'), "the name 'unloading_reflex' is taken (by the library)"),
    (dict(par='opener_force'), 'parameter opener_force: the name is a model parameter'),
    (dict(body="return {'strain_gauge_gain': 1.01}"), "unknown key 'strain_gauge_gain'"),
    (dict(body="return {'force_n': np.ones(7)}"), "table 'force_n' has shape (7,)"),
    (dict(body="return {'force_n': np.full(t_s.shape, np.nan)}"), 'NaN or infinite'),
    (dict(body="raise KeyError('tongue')"), "tables raised KeyError: 'tongue'"),
    (dict(body="return [1.0]"), 'tables must return a dict or None, not list'),
    (dict(extra="\n    def apply(self, params, values):\n        return params[:3]\n"),
     'apply must return a finite parameter vector'),
]


@pytest.mark.parametrize('kwargs, expect', CASES)
def test_bad_plugin_is_refused_with_one_line_naming_it(tmp_path, kwargs, expect):
    f = _plugin(tmp_path, **kwargs)
    with pytest.raises(PluginError) as err:
        load_plugin(f)
    msg = str(err.value)
    assert expect in msg, msg
    assert str(f) in msg and '\n' not in msg
    cli.assert_refused_in_one_line(cli.list_mechanisms(f), expect)


def test_two_plugins_of_one_name_are_refused(tmp_path):
    a = _plugin(tmp_path, name='same')
    b = tmp_path / 'other.py'
    b.write_text(a.read_text())
    r = cli.list_mechanisms(a, b)
    assert r.returncode == 2 and "the name 'same' is taken (by the plug-in given before)" in \
        r.stderr


def test_a_plugin_that_declares_it_sets_a_registry_slot_may(tmp_path):
    f = _plugin(tmp_path, par='tooth_suspension_damping', lo=0.0, hi=400.0, phys=(10.0, 50.0),
                extra='    sets_registry = True\n')
    assert load_plugin(f).parameters[0].name == 'tooth_suspension_damping'


def test_nan_at_another_value_stops_synth_without_writing_a_set(tmp_path):
    """A table that is finite at the probe's mid-range but NaN at the synthesized magnitude."""
    f = _plugin(tmp_path, name='nan_late', body="v = values['p_force_n']\n"
                "        return {'force_n': np.full(t_s.shape, np.nan if v > 1.8 else v)}")
    out = tmp_path / 'set'
    cli.assert_refused_in_one_line(cli.synth_small('nan_late', f, out),
                                   "mechanism nan_late: table 'force_n' has NaN or infinite "
                                   'values')
    cli.assert_no_set_written(out)


def test_a_syntax_error_is_one_line(tmp_path):
    f = tmp_path / 'broken.py'
    f.write_text('class (:\n')
    with pytest.raises(PluginError, match='failed to import: SyntaxError'):
        load_plugin(f)


def test_every_library_mechanism_takes_its_bounds_from_its_registry_slot():
    for m in LIBRARY.values():
        for q in m.parameters:
            reg = REGISTRY[q.name]
            assert (q.lower, q.upper) == (reg.lower, reg.upper), (m.name, q.name)
            assert reg.lower <= q.physiological[0] <= q.physiological[1] <= reg.upper


def test_registry_parameter_reads_unit_and_bounds_from_the_slot():
    q = registry_parameter('reflex_latency', (0.008, 0.014), 'latency')
    reg = REGISTRY['reflex_latency']
    assert (q.unit, q.lower, q.upper) == (reg.unit, reg.lower, reg.upper)
    assert registry_parameter('reflex_latency', (0.008, 0.014)).description == reg.description
    for m in LIBRARY.values():
        assert all(q.unit == REGISTRY[q.name].unit for q in m.parameters), m.name
    with pytest.raises(PluginError, match="'reflex_lag' is no registry slot"):
        registry_parameter('reflex_lag', (0.0, 1.0))


def test_fixed_is_read_only_and_not_shared():
    m = LIBRARY['unloading_reflex']
    with pytest.raises(TypeError):
        m.fixed['reflex_time_constant'] = 1.0
    assert LIBRARY['hyoid_mobility'].fixed == {}
