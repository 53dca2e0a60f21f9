"""
The one registry of model parameters: value, unit, bounds and provenance.

Every parameter of the jaw model lives here, in SI units.  Three kinds of provenance:

* ``paper``: a quote of Slager et al. (1997), J. Neurophysiol. 78:3222-3233;
* ``tuned``: one of the seven parameters the paper tuned (its Table A4A);
* ``reconstructed``: a value the seed text does not give (its appendix tables are missing).

Two parameter sets fill the tuned and reconstructed values (``PARAMETER_SETS``):

* ``paper``: every value the paper states, its tuned results included (5 % tendon strain,
  12 % and 83 % type-2 fibres, 5.1 N Fopeners); only what the lost tables held (three tuned
  values the text does not give, and the appendix values) is fitted, to the claims of group
  ``fit`` only (``data/paper.json``);
* ``reconstructed``: the earlier fit of all fifteen values to claims R1-R14
  (``data/reconstructed.json``), kept for comparison.

``REGISTRY`` and ``defaults()`` are the set ``DEFAULT_SET``; ``parameter_set(name)`` and
``set_values(name)`` give either.  The values below are the fits' starting point.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import pathlib

import numpy as np

DATA_DIR = pathlib.Path(__file__).with_name('data')
RECONSTRUCTED_FILE = DATA_DIR / 'reconstructed.json'
PAPER_FILE = DATA_DIR / 'paper.json'
PARAMETER_SETS = ('paper', 'reconstructed')
SET_FILES = {'paper': PAPER_FILE, 'reconstructed': RECONSTRUCTED_FILE}
# the set the rig, the analysis and the mismatch finder run on (see README "Model")
DEFAULT_SET = 'reconstructed'

# The tuned results the paper's text states (its Table A4A itself is missing); the ``paper``
# set uses them as given, with its quote (each one's description) as the provenance.
PAPER_TUNED_RESULTS = {'tendon_strain_at_fmax': 0.05, 'closer_type2_fraction': 0.12,
                       'opener_type2_fraction': 0.83, 'opener_force': 5.1}
# A reconstructed value of the ``paper`` set that its fit leaves at a bound, and why (the
# test of the registry requires a reason for each; see README "Model").
AT_BOUND_REASONS = {
    'device_magnet_time_constant':
        'sits at its lower bound 0.1 ms, the paper\'s integration step ("Numerical integration '
        'with time steps of 0.1 ms allowed accurate calculation of the changing time-, '
        'position-, and velocity-dependent forces (Fclosers, Fopeners, and Fresistance)"), '
        'below which a decay is not one the paper\'s model resolves; the fit wants the magnet '
        'gone at once (its cost with the other values held: 2.68 at 0.1 ms, 3.43 at 0.2 ms, '
        '6.33 at 0.5 ms, 9.03 at 1 ms; v2.2 fit): the fit group\'s Fig. 7 numbers at 13 ms '
        'need every bit of the device\'s give, a structural misfit of the model\'s speed (its '
        'Fig. 7 movement lasts 13.7 ms, the paper\'s "within 13 ms"), so Fig. 4B\'s visible '
        'Fmagnet decay is not reproduced; the gap law (device_magnet_gap) then does not change '
        'the cost (2.679 at 0 and at 2 mm) and is not identified',
}
# Bounds of the ``paper`` set that differ from the registry's, with the reason (the default
# set keeps the registry's, so the rig and the mismatch finder run as before).
PAPER_BOUNDS = {
    'device_offset_force': (
        -10.0, 10.0,
        'either sign: the dry friction resists the closing, the imbalance of the lower bar may '
        'help it ("When the solenoid was switched off, the lower bar dropped at the back, and '
        'its bitten end was lifted up"), so their resultant is not bounded by 0'),
}
# Device values the registry chooses (not fitted) that the ``paper`` set fits, and why: since
# v2.2 the device trials run past the first contact, and the end stop then acts on the fit
# group's 13 ms readings (their window reaches past the model's first contact).
_END_STOP_FITTED = (
    'fitted in the paper set (v2.2): "The contribution of each of the four forces (Foffset, '
    'Fmagnet, Fvibration and Fend) to Fresistance ... was established by the above-mentioned '
    'search method", a value of the lost device table; the rubber cap ("To buffer the shock of '
    'collision, this screw was covered with a rubber cap") acts on the Fig. 7 numbers at 13 ms, '
    'the end of the paper\'s trial, once the bar reaches its rest before about 14.7 ms')
PAPER_FITTED_DEVICE = {'device_end_stiffness': _END_STOP_FITTED,
                       'device_end_damping': _END_STOP_FITTED}
# where the ``paper`` set's fit starts for values whose registry default is a switch (0 = off)
PAPER_FIT_START = {'device_magnet_gap': 0.5e-3, 'device_magnet_time_constant': 1.0e-3}


@dataclasses.dataclass(frozen=True)
class Parameter:
    """One model parameter (SI units)."""

    name: str
    value: float
    unit: str
    lower: float
    upper: float
    kind: str          # 'paper' | 'tuned' | 'reconstructed' | 'mechanism'
    provenance: str    # a quote of the paper, or how the value was fitted
    description: str

    def check(self, value: float) -> None:
        """Raise ValueError naming the parameter when ``value`` is outside its bounds."""
        if not (self.lower <= value <= self.upper):
            raise ValueError(
                f'parameter {self.name} = {value:g} {self.unit} is outside its allowed range '
                f'[{self.lower:g}, {self.upper:g}] {self.unit}')


_P = Parameter     # the constructor, short, for the table below (the index is INDEX)
_MECH = ('mechanism: left out of the paper\'s model (zero there); see '
         'jaw_sim_pkg.mechanisms for its description and literature')
_FIT = ('fitted: Nelder-Mead within the bounds to the paper\'s reported numbers '
        '(claims R1-R14), seeded, by jaw_sim_pkg.fitting.reconstruct')
_FIT_PAPER = ('fitted: Nelder-Mead within the bounds to the claims of group "fit" only '
              '(the held-out claims are not used), the paper\'s stated values fixed, seeded, by '
              'jaw_sim_pkg.fitting.reconstruct --parameters paper')

_DEFINITIONS = [
    # --- fibre active force-length (Otten 1987a), both muscles
    _P('fl_a', 2.46, '1', 2.46, 2.46, 'paper',
       '"The values obtained were: a = 2.46, b = 0.545, and s = 0.216."',
       'roundness of the active force-length curve exp(-|(l^b - 1)/s|^a)'),
    _P('fl_b', 0.545, '1', 0.545, 0.545, 'paper',
       '"The values obtained were: a = 2.46, b = 0.545, and s = 0.216."',
       'skewness of the active force-length curve'),
    _P('fl_s', 0.216, '1', 0.216, 0.216, 'paper',
       '"The values obtained were: a = 2.46, b = 0.545, and s = 0.216."',
       'width of the active force-length curve'),
    # --- force-velocity (Otten 1987a, Close 1964)
    _P('k_slow', 0.17, '1', 0.17, 0.17, 'paper',
       '"linearly interpolating between the values k = 0.17 for slow fibers and k = 0.25 for '
       'fast fibers"', 'Hill curvature constant of type-1 (slow) fibres'),
    _P('k_fast', 0.25, '1', 0.25, 0.25, 'paper',
       '"linearly interpolating between the values k = 0.17 for slow fibers and k = 0.25 for '
       'fast fibers"', 'Hill curvature constant of type-2 (fast) fibres'),
    _P('vmax_slow', 7.1, 'optimal fibre lengths/s', 7.1, 7.1, 'paper',
       '"Vmax = 7.1 fiber lengths/s for slow fibers"',
       'maximal shortening velocity of slow fibres at full activation'),
    _P('vmax_fast', 18.3, 'optimal fibre lengths/s', 18.3, 18.3, 'paper',
       '"Vmax = 18.3 fiber lengths/s for fast fibers"',
       'maximal shortening velocity of fast fibres at full activation'),
    _P('vmax_recruitment_floor', 0.35, '1', 0.05, 1.0, 'reconstructed', _FIT,
       'Vmax(R) = Vmax (floor + (1 - floor) R): "The shortening velocity attainable depends on '
       'recruitment (Julian and Moss 1981) and was calculated from Vmax and recruitment using a '
       'relationship from Otten (1987a)"; the relationship is not in the seed text'),
    _P('fv_eccentric_asymptote', 1.8, 'Fisometric', 1.1, 1.8, 'reconstructed', _FIT,
       'force asymptote of the eccentric (lengthening) branch, in units of isometric force'),
    _P('fv_eccentric_slope_ratio', 4.0, '1', 1.0, 6.0, 'reconstructed', _FIT,
       'slope of the eccentric branch at v = 0 relative to the concentric slope (Katz 1939)'),
    # --- passive force-length of the fibres (identical, normalized, for both muscles)
    _P('passive_slack_length', 1.0, 'optimal fibre lengths', 1.0, 1.0, 'reconstructed',
       'reconstructed: passive force taken to start at the optimal length (a convention; the '
       'paper tuned the passive curve with two parameters, passive_stiffness and passive_scale)',
       'normalized fibre length where passive force starts'),
    _P('passive_stiffness', 7.5, '1/optimal fibre length', 2.0, 30.0, 'tuned', _FIT,
       '"Identical passive force-length relationships of the muscle fibers were tuned for muscles '
       '1 and 2 after normalizing for both optimal length and maximal isometric active muscle '
       'force"; exponential rate of the passive force-length curve '
       'Fpassive = Fmax passive_scale (exp(passive_stiffness (l - l_slack)) - 1)'),
    _P('passive_scale', 0.0076, 'Fmax', 1e-4, 0.05, 'tuned', _FIT,
       'amplitude of the passive force-length curve in units of Fmax'),
    # --- tendinous sheet
    _P('tendon_strain_at_fmax', 0.05, '1', 0.04, 0.08, 'tuned', _FIT,
       '"Tendinous sheet strain was kept within boundaries of 4-8% while optimizing and was left '
       'by the procedure at a value of 5% of their rest length at maximal isometric muscle '
       'force"'),
    _P('tendon_shape', 5.0, '1', 0.5, 8.0, 'tuned', _FIT,
       'exponential shape of the tendon force-strain curve; "This still leaves us with a choice '
       'for the stiffness of the tendinous sheets ... kept identical for the sheets of muscles 1 '
       'and 2 relative to the maximal forces of the muscles"'),
    _P('tendon_damping', 5.0, 'N s/m', 5.0, 5.0, 'paper',
       '"We chose a low damping coefficient of the tendinous sheets of 5 N s/m (Table A4B)."',
       'damping of the tendinous sheet, both muscles'),
    _P('closer_tendon_rest_length', 0.12, 'm', 0.03, 0.30, 'reconstructed', _FIT,
       'rest (slack) length of the closer tendinous sheet after the db/di magnification '
       '(Table A3, missing from the seed text)'),
    _P('opener_tendon_rest_length', 0.03, 'm', 0.005, 0.12, 'reconstructed', _FIT,
       'rest (slack) length of the opener tendinous sheet (Table A3, missing)'),
    # --- closers (muscle 1)
    _P('closer_fmax', 622.0, 'N', 622.0, 622.0, 'paper', '"Fb1max appeared to be 622 N"',
       'maximal isometric force of the closers at the canines'),
    _P('closer_optimal_fibre_length', 0.0756, 'm', 0.0756, 0.0756, 'paper',
       '"the optimal fiber length of muscle 1 is 75.6 mm"', 'closer optimal fibre length'),
    _P('closer_type2_fraction', 0.12, '1', 0.0, 0.30, 'tuned', _FIT,
       '"the fiber type composition appeared to be 88% type 1 and 12% type 2 for muscle 1 (after '
       'applying boundaries of 0-30% type 2)"'),
    _P('closer_norm_fibre_length_ref', 1.22, 'optimal fibre lengths', 1.22, 1.22, 'paper',
       '"we arrived at a normalized length of muscle 1 of 1.22 and 1.10 ... at a mouth opening of '
       '33.5 and 24.5 mm" (read here as the fibre length at the 100 N, 33.5 mm bite of Fig. 8)',
       'closer normalized fibre length at the reference bite'),
    _P('closer_internal_mass', 0.020, 'kg', 0.020, 0.020, 'paper',
       '"The masses of the jaw-closing and -opening muscles were calculated to be 0.060 and 0.015 '
       'kg ... one part included in the model as internal muscle masses"',
       'internal mass of the closers (one third of 0.060 kg)'),
    # --- openers (muscle 2)
    _P('opener_fmax', 288.0, 'N', 288.0, 288.0, 'paper', '"Fb2max amounted to 288 N"',
       'maximal isometric force of the openers at the canines'),
    _P('opener_optimal_fibre_length', 0.0451, 'm', 0.0451, 0.0451, 'paper',
       '"[the optimal fiber length] of muscle 2 is 45.1 mm"', 'opener optimal fibre length'),
    _P('opener_type2_fraction', 0.83, '1', 0.60, 0.90, 'tuned', _FIT,
       '"17% type 1 and 83% type 2 for muscle 2 (after applying boundaries of 60-90% type 2)"'),
    _P('opener_norm_fibre_length_ref', 0.71, 'optimal fibre lengths', 0.71, 0.71, 'paper',
       '"[a normalized length] of muscle 2 of 0.71 and 0.91 at a mouth opening of 33.5 and 24.5 '
       'mm"',
       'opener normalized fibre length at the reference bite'),
    _P('opener_internal_mass', 0.005, 'kg', 0.005, 0.005, 'paper',
       '"calculated to be 0.060 and 0.015 kg ... divided ... in three equal parts"',
       'internal mass of the openers (one third of 0.015 kg)'),
    _P('opener_force', 5.1, 'N', 0.5, 20.0, 'tuned', _FIT,
       '"As a result of the optimization procedure, the force exerted by the cocontracting '
       'jaw-opening muscles appeared to be 5.1 N."'),
    # --- geometry of the reference bite
    _P('reference_mouth_opening', 0.0335, 'm', 0.0335, 0.0335, 'paper',
       '"at a mouth opening of 33.5 ... mm"', 'mouth opening of the reference geometry'),
    _P('reference_bite_force', 100.0, 'N', 100.0, 100.0, 'paper',
       'Fig. 8: "initial bite force, 100 N; initial mouth opening, 33.5 mm"',
       'bite force at which the reference normalized fibre lengths hold'),
    # --- mandible, tooth suspension, lower bar
    _P('mandible_mass', 0.230, 'kg', 0.230, 0.230, 'paper',
       '"The effective mass of the mandible and the jaw muscles at the level of the incisors was '
       'calculated to be 0.230 kg."', 'effective mass of the mandible'),
    _P('tooth_suspension_stiffness', 1.0e6, 'N/m', 1.0e5, 5.0e6, 'reconstructed', _FIT,
       '"The mandible is attached to the lower bar of the unloading device by means of a stiff '
       'spring, simulating the suspension of the dental elements." (value not given)'),
    _P('lower_bar_mass', 1.40, 'kg', 1.40, 1.40, 'paper',
       '"The effective mass of the lower bar at the bite point was 1.40 kg."',
       'effective mass of the lower bar at the bite point'),
    # --- device (Fresistance components); "established by the above-mentioned search method"
    _P('device_offset_force', 2.0, 'N', 0.0, 10.0, 'reconstructed', _FIT,
       'Foffset: "the resultant of dry friction between the lower bar and apparatus and an '
       'imbalance of the lower bar" (value not given)'),
    _P('device_magnet_time_constant', 1.0e-3, 's', 1.0e-4, 1.0e-2, 'reconstructed', _FIT,
       'Fmagnet: "the decaying remnants of the magnetic field"; Fmagnet(0) = Fstart - Foffset '
       'so Fresistance is continuous at the release'),
    _P('device_magnet_gap', 0.0, 'm', 0.0, 2.0e-3, 'reconstructed', _FIT,
       'equivalent air gap of the solenoid\'s magnetic circuit: Fmagnet falls as '
       '(1 + x/gap)^-2 with the bar travel x (the pull on an armature falls with the gap it '
       'opens); 0 = no gap dependence (the earlier law, which the reconstructed set keeps)'),
    _P('device_vibration_amplitude', 0.05, 'Fstart', 0.0, 0.3, 'reconstructed',
       'reconstructed: chosen to give a visible damped ripple as in Fig. 4B (not fitted: the '
       'paper gives no number)',
       'Fvibration: "a time varying force originating in a damped vibration of the lower bar"'),
    _P('device_vibration_frequency', 250.0, 'Hz', 50.0, 1000.0, 'reconstructed',
       'reconstructed: chosen as for device_vibration_amplitude (not fitted)',
       'Fvibration frequency'),
    _P('device_vibration_time_constant', 3.0e-3, 's', 5e-4, 2e-2, 'reconstructed',
       'reconstructed: chosen as for device_vibration_amplitude (not fitted)',
       'Fvibration decay time'),
    _P('device_end_stiffness', 1.0e8, 'N/m^1.5', 1e5, 1e9, 'reconstructed',
       'reconstructed: Hunt-Crossley contact of the rubber cap, chosen so the bar stops within '
       '~1 ms (not fitted: the paper only reports the travel to first contact)',
       'Fend: "formed by the 1st contact of the lower bar with its rubber rest"'),
    _P('device_end_damping', 3.0, 's/m', 0.0, 10.0, 'reconstructed',
       'reconstructed: as device_end_stiffness (not fitted)',
       'Hunt-Crossley damping of the rubber cap'),
    # --- candidate mechanisms left out of the paper's model (jaw_sim_pkg.mechanisms);
    # zero switches each off, so the baseline model is the paper's.
    _P('hyoid_follow_fraction', 0.0, '1', 0.0, 0.6, 'mechanism', _MECH,
       'fraction of the jaw\'s closing that the opener origin (hyoid bone) follows'),
    _P('force_depression', 0.0, '1/optimal fibre length', 0.0, 3.0, 'mechanism', _MECH,
       'loss of active force per optimal length of shortening since the release'),
    _P('force_enhancement', 0.0, '1/optimal fibre length', 0.0, 5.0, 'mechanism', _MECH,
       'gain of active force per optimal length of stretch since the release'),
    _P('short_range_stiffness', 0.0, 'R Fmax per optimal fibre length', 0.0, 200.0,
       'mechanism', _MECH, 'stiffness of attached cross-bridges around the static length'),
    _P('short_range_extent', 0.01, 'optimal fibre lengths', 0.002, 0.05, 'mechanism', _MECH,
       'elastic limit of the short-range stiffness (beyond it the bridges detach)'),
    _P('reflex_depth', 0.0, '1', 0.0, 0.8, 'mechanism', _MECH,
       'fractional drop of closer recruitment in the unloading reflex'),
    _P('reflex_latency', 0.012, 's', 0.006, 0.025, 'mechanism', _MECH,
       'latency of the closer unloading reflex'),
    _P('reflex_time_constant', 0.003, 's', 0.001, 0.01, 'mechanism', _MECH,
       'time constant of the reflex drop once it starts'),
    _P('deactivation_depth', 0.0, '1', 0.0, 0.6, 'mechanism', _MECH,
       'fractional drop of closer recruitment after the release (activation dynamics)'),
    _P('deactivation_time_constant', 0.008, 's', 0.002, 0.04, 'mechanism', _MECH,
       'time constant of that drop'),
    _P('sarcomere_length_spread', 0.0, '1', 0.0, 0.2, 'mechanism', _MECH,
       'relative SD of sarcomere length among parallel fibres (flattens force-length)'),
    _P('tooth_suspension_damping', 0.0, 'N s/m', 0.0, 400.0, 'mechanism', _MECH,
       'viscous damping of the periodontal ligament in parallel with its stiffness'),
    _P('strain_gauge_time_constant', 0.0, 's', 0.0, 1.0e-3, 'mechanism', _MECH,
       'first-order lag of the strain-gauge force signal'),
    _P('position_sensor_delay', 0.0, 's', 0.0, 1.0e-3, 'mechanism', _MECH,
       'pure delay of the lower-bar position signal'),
    # --- alternative constitutive laws (model-form candidates of the mismatch finder); zero is
    # the paper's law
    _P('tendon_linear_fraction', 0.0, '1', 0.0, 1.0, 'mechanism', _MECH,
       'share of a linear term in the tendinous sheet\'s force-strain law (0: the paper\'s '
       'exponential toe; 1: linear), the curve still reaching Fmax at its strain'),
    # --- calibration of the strain gauge (the rig's gauge_gain and gauge_offset); 1 and 0 are
    # an exact gauge, as the paper's model assumes
    _P('strain_gauge_gain', 1.0, '1', 0.8, 1.2, 'calibration',
       'calibration: an exact strain gauge (the paper compares the model with calibrated '
       'recordings); fitted per recording set by the mismatch finder',
       'gain error of the strain-gauge force reading'),
    _P('strain_gauge_offset', 0.0, 'N', -10.0, 10.0, 'calibration',
       'calibration: an exact strain gauge; fitted per recording set by the mismatch finder',
       'offset of the strain-gauge force reading'),
]

NAMES = tuple(p.name for p in _DEFINITIONS)
INDEX = {name: i for i, name in enumerate(NAMES)}
N_PARAMS = len(NAMES)
TUNABLE = tuple(p.name for p in _DEFINITIONS if p.kind in ('tuned', 'reconstructed')
                and p.lower < p.upper)
MECHANISM_PARAMETERS = tuple(p.name for p in _DEFINITIONS if p.kind == 'mechanism')


def _load(set_name: str) -> dict:
    f = SET_FILES[set_name]
    if f.exists():
        return json.loads(f.read_text())
    return {'values': {}}


def parameter_set(set_name: str) -> dict:
    """
    Return name -> Parameter for one parameter set (``PARAMETER_SETS``).

    Raises ValueError naming the set and the allowed ones for an unknown name.
    """
    if set_name not in PARAMETER_SETS:
        raise ValueError(f'parameter set {set_name!r} is unknown; allowed: '
                         f'{", ".join(PARAMETER_SETS)}')
    fitted = _load(set_name).get('values', {})
    reg = {}
    for p in _DEFINITIONS:
        if set_name == 'paper' and p.name in PAPER_TUNED_RESULTS:
            p = dataclasses.replace(p, value=PAPER_TUNED_RESULTS[p.name],
                                    provenance='paper (its tuned result): ' + p.description)
        elif p.name in fitted:
            prov = p.provenance
            if set_name == 'paper' and p.provenance == _FIT:
                prov = _FIT_PAPER + ('; ' + AT_BOUND_REASONS[p.name]
                                     if p.name in AT_BOUND_REASONS else '')
            elif set_name == 'paper' and p.name in PAPER_FITTED_DEVICE:
                prov = _FIT_PAPER + '; ' + PAPER_FITTED_DEVICE[p.name] + (
                    '; ' + AT_BOUND_REASONS[p.name] if p.name in AT_BOUND_REASONS else '')
            p = dataclasses.replace(p, value=float(fitted[p.name]), provenance=prov)
        if set_name == 'paper' and p.name in PAPER_BOUNDS:
            lo, hi, why = PAPER_BOUNDS[p.name]
            p = dataclasses.replace(p, lower=lo, upper=hi,
                                    description=f'{p.description}; bounds: {why}')
        reg[p.name] = p
    return reg


def set_values(set_name: str) -> np.ndarray:
    """Return one parameter set's values as a flat float64 vector (order of ``NAMES``)."""
    reg = parameter_set(set_name)
    return np.array([reg[n].value for n in NAMES], dtype=np.float64)


def fitted_names(set_name: str) -> tuple:
    """Names the reconstruction fits for a set (tunable, not chosen, not stated by the paper)."""
    return tuple(n for n in TUNABLE
                 if ('not fitted' not in REGISTRY[n].provenance
                     or (set_name == 'paper' and n in PAPER_FITTED_DEVICE))
                 and not (set_name == 'paper' and n in PAPER_TUNED_RESULTS))


REGISTRY = parameter_set(DEFAULT_SET)


def defaults() -> np.ndarray:
    """Return the registry's values as a flat float64 vector (order of ``NAMES``)."""
    return np.array([REGISTRY[n].value for n in NAMES], dtype=np.float64)


def starting_values(set_name: str = 'reconstructed') -> np.ndarray:
    """Return the values a set's fit starts from (before its data file)."""
    vec = np.array([p.value for p in _DEFINITIONS], dtype=np.float64)
    if set_name == 'paper':
        for n, v in {**PAPER_TUNED_RESULTS, **PAPER_FIT_START}.items():
            vec[INDEX[n]] = v
    return vec


def fitted_in_file(set_name: str) -> tuple:
    """Names whose value a set's data file holds."""
    return tuple(_load(set_name).get('values', {}))


def make(**overrides: float) -> np.ndarray:
    """Return a parameter vector with some values replaced, each checked against its bounds."""
    vec = defaults()
    for name, value in overrides.items():
        if name not in INDEX:
            raise KeyError(f'unknown parameter {name!r}; known: {", ".join(NAMES)}')
        REGISTRY[name].check(float(value))
        vec[INDEX[name]] = float(value)
    return vec


def as_dict(vec: np.ndarray) -> dict:
    """Name -> value for a parameter vector."""
    return {n: float(vec[i]) for i, n in enumerate(NAMES)}


def check_vector(vec: np.ndarray) -> None:
    """Raise ValueError for the first value outside its bounds."""
    for i, n in enumerate(NAMES):
        REGISTRY[n].check(float(vec[i]))


def parameter_hash(vec: np.ndarray) -> str:
    """Return a short stable hash of a parameter vector (recorded in bag metadata)."""
    return hashlib.sha256(np.ascontiguousarray(vec, dtype=np.float64).tobytes()).hexdigest()[:16]


def table_markdown(registry: dict = None) -> str:
    """Return a registry (default ``REGISTRY``) as a markdown table (README, reproduce)."""
    registry = REGISTRY if registry is None else registry
    rows = ['| name | value | unit | bounds | kind | provenance |', '|---|---|---|---|---|---|']
    for n in NAMES:
        p = registry[n]
        rows.append(f'| {n} | {p.value:.6g} | {p.unit} | [{p.lower:g}, {p.upper:g}] | {p.kind} '
                    f'| {p.provenance.replace("|", "/")} |')
    return '\n'.join(rows)
