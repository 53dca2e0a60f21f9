"""The parameter registry: every value has a unit, bounds and a provenance; two parameter sets."""

import json
import re

import pytest

from jaw_sim_pkg.model import parameters


@pytest.mark.parametrize('set_name', parameters.PARAMETER_SETS)
def test_every_parameter_is_documented_and_in_bounds(set_name):
    for name, p in parameters.parameter_set(set_name).items():
        assert p.unit and p.description and p.provenance, name
        assert p.lower <= p.value <= p.upper, name
        assert p.kind in ('paper', 'tuned', 'reconstructed', 'mechanism', 'calibration'), name
        if p.kind == 'paper':
            assert '"' in p.provenance, f'{name}: a paper value needs a quote'
        elif p.kind == 'mechanism':
            assert p.provenance.startswith('mechanism:'), name
        elif p.kind == 'calibration':
            assert p.provenance.startswith('calibration:'), name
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


def test_paper_bounds_differ_only_in_the_paper_set_and_say_why():
    # Foffset is a resultant of friction (resisting) and the bar's imbalance (which may help):
    # the paper set lets it take either sign; the registry (the finder's) keeps [0, 10] N
    paper = parameters.parameter_set('paper')
    for name, (lo, hi, why) in parameters.PAPER_BOUNDS.items():
        assert (paper[name].lower, paper[name].upper) == (lo, hi), name
        assert why in paper[name].description and '"' in why, name
        assert (parameters.REGISTRY[name].lower, parameters.REGISTRY[name].upper) != (lo, hi)
    assert parameters.REGISTRY['device_offset_force'].lower == 0.0


def test_unknown_parameter_set_is_named():
    with pytest.raises(ValueError, match="parameter set 'fitted' is unknown; allowed: paper, "
                                         "reconstructed"):
        parameters.parameter_set('fitted')


def test_the_baseline_model_has_every_mechanism_switched_off():
    for name in parameters.MECHANISM_PARAMETERS:
        p = parameters.REGISTRY[name]
        if p.lower == 0.0:
            assert p.value == 0.0, name


# paper values that are not a number of their quote as they stand: derived as stated
_DERIVED = {'closer_internal_mass': 0.060 / 3, 'opener_internal_mass': 0.015 / 3}
_UNIT_SCALES = (1.0, 1e-3, 1e-2)    # as quoted; mm -> m; % -> fraction


def _numbers(text):
    return [float(x) for x in re.findall(r'(?<![\w.])(\d+(?:\.\d+)?)', text)]


def test_every_paper_value_is_a_number_of_its_quote():
    # a paper value is what the quote says: 5 N s/m sheet damping, 622 N, 75.6 mm, 0.230 kg...
    for name, p in parameters.REGISTRY.items():
        if p.kind != 'paper':
            continue
        if name in _DERIVED:
            assert p.value == pytest.approx(_DERIVED[name], rel=1e-12), name
            continue
        quoted = [x * s for x in _numbers(p.provenance) for s in _UNIT_SCALES]
        assert any(abs(p.value - q) <= 1e-12 * max(1.0, abs(q)) for q in quoted), (
            f'{name} = {p.value:g} {p.unit} is no number of its quote: {p.provenance}')
        assert p.lower == p.value == p.upper, f'{name}: a paper value is fixed'


def test_fitted_values_stay_inside_the_papers_bounds():
    # Table A4A's boundaries, typed from the text: sheet strain 4-8 %, type 2 fibres 0-30 %
    # (closers) and 60-90 % (openers); the fit may not leave them
    quoted = {'tendon_strain_at_fmax': (0.04, 0.08), 'closer_type2_fraction': (0.0, 0.30),
              'opener_type2_fraction': (0.60, 0.90)}
    for name, (lo, hi) in quoted.items():
        p = parameters.REGISTRY[name]
        assert (p.lower, p.upper) == (lo, hi), name
        assert lo <= p.value <= hi, name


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
