"""The parameter registry: every value has a unit, bounds and a provenance; two parameter sets."""

import json

import pytest

from jaw_sim_pkg.model import parameters


@pytest.mark.parametrize('set_name', parameters.PARAMETER_SETS)
def test_every_parameter_is_documented_and_in_bounds(set_name):
    for name, p in parameters.parameter_set(set_name).items():
        assert p.unit and p.description and p.provenance, name
        assert p.lower <= p.value <= p.upper, name
        assert p.kind in ('paper', 'tuned', 'reconstructed', 'mechanism'), name
        if p.kind == 'paper':
            assert '"' in p.provenance, f'{name}: a paper value needs a quote'
        elif p.kind == 'mechanism':
            assert p.provenance.startswith('mechanism:'), name
        elif set_name == 'paper' and name in parameters.PAPER_TUNED_RESULTS:
            assert p.provenance.startswith('paper (its tuned result): "'), name
        else:
            assert p.provenance.startswith(('fitted:', 'reconstructed:')), name


def test_the_paper_set_uses_the_values_the_paper_states():
    # "Tendinous sheet strain ... left by the procedure at a value of 5%"; "88% type 1 and
    # 12% type 2 for muscle 1 ... 17% type 1 and 83% type 2 for muscle 2"; "the force exerted
    # by the cocontracting jaw-opening muscles appeared to be 5.1 N"
    paper = parameters.set_values('paper')
    stated = {'tendon_strain_at_fmax': 0.05, 'closer_type2_fraction': 0.12,
              'opener_type2_fraction': 0.83, 'opener_force': 5.1}
    for name, value in stated.items():
        assert paper[parameters.INDEX[name]] == value, name
    # the earlier fit moved them (kept for comparison: 4.908 N, 0.149, 0.748, 0.0504)
    recon = parameters.set_values('reconstructed')
    assert recon[parameters.INDEX['opener_force']] == pytest.approx(4.908, abs=1e-3)


def test_the_paper_set_fits_only_what_the_lost_tables_held():
    fitted = set(parameters.fitted_names('paper'))
    assert not fitted & set(parameters.PAPER_TUNED_RESULTS)
    doc = json.loads(parameters.PAPER_FILE.read_text())
    assert set(doc['values']) == fitted
    assert doc['method'] and 'seed' in doc and doc['runs'][-1]['evaluations'] > 0
    # a reconstructed value at a bound is a sign of a structural misfit: each one must be
    # listed with its reason, and the list must not hold values that left their bound
    reg = parameters.parameter_set('paper')
    at = []
    for name, value in doc['values'].items():
        p = reg[name]
        if min(value - p.lower, p.upper - value) <= 0.01 * (p.upper - p.lower):
            at.append(name)
            assert parameters.AT_BOUND_REASONS[name] in p.provenance, name
    assert sorted(at) == sorted(doc['at_bounds']) == sorted(parameters.AT_BOUND_REASONS)


def test_unknown_parameter_set_is_named():
    with pytest.raises(ValueError, match="parameter set 'fitted' is unknown; allowed: paper, "
                                         "reconstructed"):
        parameters.parameter_set('fitted')


def test_the_baseline_model_has_every_mechanism_switched_off():
    for name in parameters.MECHANISM_PARAMETERS:
        p = parameters.REGISTRY[name]
        if p.lower == 0.0:
            assert p.value == 0.0, name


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
