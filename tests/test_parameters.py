"""The parameter registry: every value has a unit, bounds and a provenance."""

import json

import pytest

from jaw_sim_pkg.model import parameters


def test_every_parameter_is_documented_and_in_bounds():
    for name, p in parameters.REGISTRY.items():
        assert p.unit and p.description and p.provenance, name
        assert p.lower <= p.value <= p.upper, name
        assert p.kind in ('paper', 'tuned', 'reconstructed', 'mechanism', 'calibration'), name
        if p.kind == 'paper':
            assert '"' in p.provenance, f'{name}: a paper value needs a quote'
        elif p.kind == 'mechanism':
            assert p.provenance.startswith('mechanism:'), name
        elif p.kind == 'calibration':
            assert p.provenance.startswith('calibration:'), name
        else:
            assert p.provenance.startswith(('fitted:', 'reconstructed:')), name


def test_the_baseline_model_has_every_mechanism_switched_off():
    for name in parameters.MECHANISM_PARAMETERS:
        p = parameters.REGISTRY[name]
        if p.lower == 0.0:
            assert p.value == 0.0, name


def test_reconstructed_values_come_from_the_fit_file():
    doc = json.loads(parameters.RECONSTRUCTED_FILE.read_text())
    assert doc['method'] and 'seed' in doc
    for name, value in doc['values'].items():
        assert parameters.REGISTRY[name].value == value
        assert parameters.REGISTRY[name].kind in ('tuned', 'reconstructed')


def test_make_rejects_out_of_range_values_with_the_name():
    with pytest.raises(ValueError, match=r'tendon_strain_at_fmax = 0.2 1 is outside its allowed '
                                         r'range \[0.04, 0.08\]'):
        parameters.make(tendon_strain_at_fmax=0.2)
    with pytest.raises(KeyError, match='unknown parameter'):
        parameters.make(no_such_thing=1.0)


def test_parameter_hash_changes_with_values():
    a = parameters.defaults()
    b = a.copy()
    b[0] *= 1.000001
    assert parameters.parameter_hash(a) != parameters.parameter_hash(b)
    assert parameters.parameter_hash(a) == parameters.parameter_hash(a.copy())
