"""
Rig parameters: names, CLI units, allowed ranges, and their validation.

The command line speaks the experimenter's units (N, mm, Hz, ms); everything past
``RigConfig.from_values`` is SI.  Every rejection is one sentence that names the parameter,
the value and the allowed range, because that sentence is all a user sees (the rig prints it
and exits with code 2).
"""

from __future__ import annotations

import dataclasses
import math

from .. import model
from ..model import conditions as model_conditions
from ..model import equilibrium
from ..model.parameters import INDEX
from ..recording import format as fmt

DT_S = 1e-4                 # the model's output step (the paper's 0.1 ms)
STEP_RATE_HZ = 10000        # 1 / DT_S; sensor rates are this divided by an integer
# internal Radau steps per 0.1 ms output step in the rig's simulator (the model's own
# default is model.simulate.N_SUB = 1): two, because the device enters each 0.1 ms block as
# a linearization of Fresistance (the magnet decays in 0.1 ms), and the finer step keeps the
# rig within 0.1 um of the exact device model
RIG_N_SUB = 2


class ConfigError(ValueError):
    """A rig parameter outside what the rig allows; the message is one sentence."""


@dataclasses.dataclass(frozen=True)
class Spec:
    """
    One command-line parameter of the rig (value in CLI units), spelled once.

    ``field`` is the RigConfig attribute it sets ('sensors.x': of its SensorConfig; default:
    the parameter's own name), ``to_si`` the factor from the CLI unit to SI.
    ``RigConfig.from_values`` and ``cli_values`` are derived from these two, and the
    RigConfig and SensorConfig field defaults from ``default``.  ``condition`` names the
    ``model.Condition`` field a trial-condition parameter is; its ``default`` (None here) is
    then the Condition's, so the model's default trial is written once, in the model.
    """

    name: str
    default: object
    kind: str            # 'float' | 'int' | 'bool' | 'str' | 'str_list'
    unit: str            # CLI unit ('' for none)
    lower: float | None = None
    upper: float | None = None
    to_si: float = 1.0   # multiply a CLI value by this for SI
    description: str = ''
    field: str = ''      # RigConfig attribute ('' = name)
    condition: str = ''  # model.Condition field ('' = a rig-only parameter)

    def __post_init__(self):
        if self.default is None and self.condition:     # the model's default trial
            object.__setattr__(self, 'default',
                               self.cli(getattr(_DEFAULT_CONDITION, self.condition)))

    @property
    def target(self) -> str:
        """Return the RigConfig attribute path this parameter sets."""
        return self.field or self.name

    def si(self, value):
        """Return the SI value of a CLI value (unchanged when the unit is SI already)."""
        return value * self.to_si if self.to_si != 1.0 else value

    def cli(self, value):
        """Return the CLI value of an SI value (the inverse of ``si``)."""
        return value * (1.0 / self.to_si) if self.to_si != 1.0 else value


_DEFAULT_CONDITION = model_conditions.Condition()
_OPENER_TUNED_N = float(model.defaults()[INDEX['opener_force']])
_F_LO, _F_HI = model_conditions.FSTART_RANGE_N
_MO_LO, _MO_HI = model_conditions.MOUTH_OPENING_RANGE_M
_TD_LO, _TD_HI = model_conditions.TRAVEL_RANGE_M
_FO_LO, _FO_HI = model_conditions.OPENER_FORCE_RANGE_N

SPECS = (
    Spec('initial_force', None, 'float', 'N', _F_LO, _F_HI, 1.0,
         'static bite force (Fstart) the subject builds up and holds before the release',
         field='initial_force_n', condition='fstart_n'),
    Spec('mouth_opening', None, 'float', 'mm', _MO_LO * 1e3, _MO_HI * 1e3, 1e-3,
         'incisor opening during the static bite',
         field='mouth_opening_m', condition='mouth_opening_m'),
    Spec('travel_distance', None, 'float', 'mm', _TD_LO * 1e3, _TD_HI * 1e3, 1e-3,
         'free travel of the lower bar from release to its end stop',
         field='travel_m', condition='travel_m'),
    Spec('opener_force', _OPENER_TUNED_N, 'float', 'N', _FO_LO, _FO_HI, 1.0,
         'co-contraction force of the openers (default: the model\'s tuned Fopeners)',
         field='opener_force_n', condition='opener_force_n'),
    Spec('free_jaw', None, 'bool', '', description='the jaw moves without the lower bar',
         condition='free_jaw'),
    Spec('sample_rate_hz', 10000, 'float', 'Hz', 1.0, STEP_RATE_HZ, 1.0,
         'sensor sample rate; must be 10000/k Hz so samples fall on the 0.1 ms steps'),
    Spec('state_rate_hz', 1000, 'float', 'Hz', 1.0, STEP_RATE_HZ, 1.0,
         'rate of /jaw/state (10000/k Hz); the sensors run at sample_rate_hz'),
    Spec('display_rate_hz', 1000, 'float', 'Hz', 1.0, STEP_RATE_HZ, 1.0,
         'rate of the per-sample sensor topics (sample_rate_hz / k); every sample at the '
         'full rate goes in /rig/sensor_block'),
    Spec('noise', False, 'bool', '',
         description='sensor imperfections on (noise, low-pass, quantization, calibration)'),
    Spec('seed', 0, 'int', '', 0, 2**32 - 1, description='seed of every random stream'),
    Spec('auto_trigger', False, 'bool', '',
         description='the device arms itself at initial_force at each trial start'),
    Spec('trials', 1, 'int', '', 1, 1_000_000,
         description='trials to run before the rig exits (a soak: many)'),
    Spec('autostart', True, 'bool', '',
         description='start trials by themselves (false: wait for /rig/start_trial)'),
    Spec('realtime', True, 'bool', '',
         description='pace simulated time to the wall clock (false: as fast as possible)'),
    Spec('bag_path', '', 'str', '',
         description='MCAP file to write ("" = bags/<timestamp>_<condition>.mcap, '
                     '"none" = no recording)'),
    Spec('overwrite', False, 'bool', '',
         description='replace an existing file at bag_path (false: refuse to start)'),
    Spec('topics', list(fmt.DEFAULT_TOPICS), 'str_list', '',
         description='topics the recorder writes'),
    Spec('block_steps', 10, 'int', 'steps', 1, 100, 1.0,
         'lockstep block while the solenoid holds the bar (10 = 1 ms)'),
    Spec('released_block_steps', 1, 'int', 'steps', 1, 100, 1.0,
         'lockstep block after the release, where Fresistance changes within 1 ms'),
    Spec('ramp_rate', 500.0, 'float', 'N/s', 10.0, 10000.0, 1.0,
         'rate at which the subject builds up (and after the trial lowers) the bite force',
         field='ramp_rate_n_s'),
    Spec('tremor', 0.0, 'float', 'N', 0.0, 10.0, 1.0,
         'RMS of the subject\'s physiological tremor (8-12 Hz) on the bite force',
         field='tremor_n'),
    Spec('after_impact', 10.0, 'float', 'ms', 0.0, 200.0, 1e-3,
         'recording after the lower bar reached its end stop (as model.simulate)',
         field='after_impact_s'),
    Spec('max_release', 200.0, 'float', 'ms', 5.0, 1000.0, 1e-3,
         'longest time after release before the trial ends without an impact',
         field='max_release_s'),
    Spec('gauge_noise', 0.2, 'float', 'N', 0.0, 50.0, 1.0,
         'strain-gauge white noise (standard deviation) when noise is on',
         field='sensors.gauge_noise_n'),
    Spec('gauge_bandwidth', 2000.0, 'float', 'Hz', 1.0, 1e6, 1.0,
         'first-order low-pass of the strain-gauge amplifier when noise is on',
         field='sensors.gauge_bandwidth_hz'),
    Spec('gauge_gain', 1.0, 'float', '', 0.5, 2.0, 1.0,
         'calibration gain error of the strain gauge when noise is on (1 = exact)',
         field='sensors.gauge_gain'),
    Spec('gauge_offset', 0.0, 'float', 'N', -50.0, 50.0, 1.0,
         'calibration offset of the strain gauge when noise is on',
         field='sensors.gauge_offset_n'),
    Spec('position_noise', 0.002, 'float', 'mm', 0.0, 1.0, 1e-3,
         'position-sensor white noise (standard deviation) when noise is on',
         field='sensors.position_noise_m'),
    Spec('position_resolution', 0.001, 'float', 'mm', 0.0, 1.0, 1e-3,
         'position-sensor quantization step when noise is on (0 = none)',
         field='sensors.position_resolution_m'),
    Spec('live_view', False, 'bool', '',
         description='serve the live topics to Foxglove on a WebSocket (127.0.0.1 only)'),
    Spec('live_view_port', 8765, 'int', '', 0, 65535,
         description='port of the live view\'s WebSocket server (0 = any free port)'),
)
SPEC = {s.name: s for s in SPECS}


def condition_values(cond: model.Condition, names=None) -> dict:
    """
    Return a model trial condition as rig parameters, in CLI units (``Spec.condition``).

    ``names`` limits it to those parameters; fields the condition leaves None are left out.
    """
    out = {}
    for spec in SPECS:
        if spec.condition and (names is None or spec.name in names):
            value = getattr(cond, spec.condition)
            if value is not None:
                out[spec.name] = bool(value) if spec.kind == 'bool' else spec.cli(value)
    return out


def _default(name: str):
    """Return the SI default of rig parameter ``name`` (a field default below)."""
    s = SPEC[name]
    value = s.si(s.default)
    if s.kind == 'float':
        return float(value)
    return tuple(value) if s.kind == 'str_list' else value


@dataclasses.dataclass(frozen=True)
class SensorConfig:
    """Sensor models (SI); ``enabled`` False makes every sensor exact."""

    enabled: bool = _default('noise')
    gauge_noise_n: float = _default('gauge_noise')
    gauge_bandwidth_hz: float = _default('gauge_bandwidth')
    gauge_gain: float = _default('gauge_gain')
    gauge_offset_n: float = _default('gauge_offset')
    position_noise_m: float = _default('position_noise')
    position_resolution_m: float = _default('position_resolution')


@dataclasses.dataclass(frozen=True)
class RigConfig:
    """Validated rig configuration, SI units (build it with ``from_values``)."""

    initial_force_n: float = _default('initial_force')
    mouth_opening_m: float = _default('mouth_opening')
    travel_m: float = _default('travel_distance')
    opener_force_n: float | None = None     # None: the model's tuned Fopeners
    free_jaw: bool = _default('free_jaw')
    sample_rate_hz: float = _default('sample_rate_hz')
    state_rate_hz: float = _default('state_rate_hz')
    display_rate_hz: float = _default('display_rate_hz')
    noise: bool = _default('noise')
    seed: int = _default('seed')
    auto_trigger: bool = _default('auto_trigger')
    trials: int = _default('trials')
    autostart: bool = _default('autostart')
    realtime: bool = _default('realtime')
    bag_path: str = _default('bag_path')
    overwrite: bool = _default('overwrite')
    topics: tuple = _default('topics')
    block_steps: int = _default('block_steps')
    released_block_steps: int = _default('released_block_steps')
    ramp_rate_n_s: float = _default('ramp_rate')
    tremor_n: float = _default('tremor')
    after_impact_s: float = _default('after_impact')
    max_release_s: float = _default('max_release')
    sensors: SensorConfig = SensorConfig()
    live_view: bool = _default('live_view')
    live_view_port: int = _default('live_view_port')

    @property
    def decimation(self) -> int:
        """Integration steps per sensor sample."""
        return int(round(STEP_RATE_HZ / self.sample_rate_hz))

    @property
    def state_decimation(self) -> int:
        """Integration steps per /jaw/state message."""
        return int(round(STEP_RATE_HZ / self.state_rate_hz))

    @property
    def display_every(self) -> int:
        """Sensor samples per message on the per-sample sensor topics."""
        return max(1, int(round(self.sample_rate_hz / self.display_rate_hz)))

    def condition(self) -> model.Condition:
        """Return the model's trial condition for this configuration."""
        return model.Condition(**{s.condition: getattr(self, s.target) for s in SPECS
                                  if s.condition})

    def with_condition(self, cond: model.Condition) -> 'RigConfig':
        """Return this configuration with another trial condition, validated as at the CLI."""
        values = self.cli_values()
        # a field the condition leaves None (opener_force): the parameter's default
        values.update({s.name: s.default for s in SPECS
                       if s.condition and getattr(cond, s.condition) is None})
        values.update(condition_values(cond))
        return RigConfig.from_values(values)

    def cli_values(self) -> dict:
        """Name -> value in CLI units (the inverse of ``from_values``), from ``SPECS``."""
        out = {}
        for spec in SPECS:
            owner, _, attr = spec.target.rpartition('.')
            out[spec.name] = spec.cli(getattr(self.sensors if owner else self, attr))
        if self.opener_force_n is None:
            out['opener_force'] = _OPENER_TUNED_N
        out['topics'] = list(self.topics)
        return out

    @staticmethod
    def from_values(values: dict | None = None, params=None) -> 'RigConfig':
        """
        Validate CLI-unit values (missing names take their defaults) into a RigConfig.

        Raises ConfigError with one sentence for the first value the rig cannot use.
        """
        values = dict(values or {})
        unknown = sorted(set(values) - set(SPEC))
        if unknown:
            raise ConfigError(f'unknown parameter {unknown[0]}; known parameters: '
                              f'{", ".join(SPEC)}.')
        v = {s.name: _coerce(s, values.get(s.name, s.default)) for s in SPECS}
        for s in SPECS:
            if s.name != 'initial_force':   # judged against this opening's own range below
                _check_range(s, v[s.name])
        k = _steps_per_sample('sample_rate_hz', v['sample_rate_hz'])
        k_state = _steps_per_sample('state_rate_hz', v['state_rate_hz'])
        display = min(v['display_rate_hz'], STEP_RATE_HZ / k)    # at most every sample
        if 'display_rate_hz' not in values:     # the default: the nearest rate that fits
            display = STEP_RATE_HZ / k / max(1, round(STEP_RATE_HZ / k / display))
        k_display = _steps_per_sample('display_rate_hz', display)
        if k_display % k:
            raise ConfigError(
                f'display_rate_hz = {display:g} Hz does not fall on the sensor samples of '
                f'sample_rate_hz = {STEP_RATE_HZ / k:g} Hz; allowed: sample_rate_hz / k for '
                'an integer k >= 1.')
        top, sensors = {}, {'enabled': v['noise']}
        for spec in SPECS:
            owner, _, attr = spec.target.rpartition('.')
            (sensors if owner else top)[attr] = spec.si(v[spec.name])
        top.update(sample_rate_hz=STEP_RATE_HZ / k, state_rate_hz=STEP_RATE_HZ / k_state,
                   display_rate_hz=STEP_RATE_HZ / k_display, topics=tuple(v['topics']))
        if top['opener_force_n'] == _OPENER_TUNED_N:    # the model's own Fopeners
            top['opener_force_n'] = None
        cfg = RigConfig(**top, sensors=SensorConfig(**sensors))
        check_condition(cfg.condition(), params)
        return cfg


def _steps_per_sample(name: str, rate_hz: float) -> int:
    k = int(round(STEP_RATE_HZ / rate_hz))
    if k < 1 or abs(STEP_RATE_HZ / k - rate_hz) > 1e-9 * rate_hz:
        raise ConfigError(
            f'{name} = {rate_hz:g} Hz does not fall on the 0.1 ms integration steps; allowed: '
            '10000/k Hz for an integer k >= 1, such as 10000, 5000, 2500, 2000 or 1000 Hz.')
    return k


def _fmt(value) -> str:
    return f'{value:g}' if isinstance(value, float) else repr(value)


def _range_text(s: Spec) -> str:
    unit = f' {s.unit}' if s.unit else ''
    if s.kind == 'int':
        return f'{int(s.lower)}-{int(s.upper)}{unit}'
    return f'{s.lower:g}-{s.upper:g}{unit}'


def _coerce(s: Spec, value):
    """Type-check one value; integers are accepted for float parameters (``-p f:=100``)."""
    unit = f' ({s.unit})' if s.unit else ''
    if s.kind == 'float':
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f'{s.name} = {value!r} is not a number{unit}; allowed range: '
                              f'{_range_text(s)}.')
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f'{s.name} = {value} is not a finite number; allowed range: '
                              f'{_range_text(s)}.')
        return value
    if s.kind == 'int':
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f'{s.name} = {value!r} is not an integer; allowed range: '
                              f'{_range_text(s)}.')
        return value
    if s.kind == 'bool':
        if not isinstance(value, bool):
            raise ConfigError(f'{s.name} = {value!r} is not a boolean; allowed: true or false.')
        return value
    if s.kind == 'str':
        if not isinstance(value, str):
            raise ConfigError(f'{s.name} = {value!r} is not a string.')
        return value
    if s.kind == 'str_list':
        if isinstance(value, str):
            value = [t for t in value.replace(',', ' ').split() if t]
        if not isinstance(value, (list, tuple)) or not all(isinstance(t, str) for t in value):
            raise ConfigError(f'{s.name} = {value!r} is not a list of topic names.')
        if not value or not all(t.startswith('/') for t in value):
            raise ConfigError(f'{s.name} = {list(value)!r} must name at least one topic, each '
                              'starting with "/".')
        return list(value)
    raise AssertionError(s.kind)


def _check_range(s: Spec, value) -> None:
    if s.lower is None or s.kind not in ('float', 'int'):
        return
    if not (s.lower <= value <= s.upper):
        unit = f' {s.unit}' if s.unit else ''
        raise ConfigError(f'{s.name} = {_fmt(value)}{unit} is outside the allowed range '
                          f'{_range_text(s)}.')


def check_condition(cond: model.Condition, params=None) -> None:
    """Raise ConfigError (one sentence) when the subject cannot hold ``cond``'s bite."""
    p = model.defaults() if params is None else params
    try:
        # the geometry first: the bite force is judged against this opening's own range
        dataclasses.replace(cond, fstart_n=model_conditions.FSTART_RANGE_N[0]).validate()
    except model.ConditionError as error:
        raise ConfigError(f'{error}.') from None
    f_lo, f_hi = model_conditions.FSTART_RANGE_N
    if f_lo <= cond.fstart_n <= f_hi and equilibrium.holdable(p, cond):
        return
    lo = equilibrium.lowest_holdable_force_n(p, dataclasses.replace(cond, fstart_n=min(max(
        cond.fstart_n, f_lo), f_hi)))
    hi = equilibrium.highest_holdable_force_n(p, cond)
    mo = cond.mouth_opening_m * 1e3
    if not math.isfinite(lo) or lo > hi:
        raise ConfigError(f'mouth_opening = {mo:g} mm allows no static bite with '
                          f'opener_force = {_opener(p, cond):g} N; choose another opening.')
    if cond.fstart_n > hi and hi < f_hi:
        raise ConfigError(f'initial_force = {cond.fstart_n:g} N is beyond what the closers can '
                          f'give at mouth_opening = {mo:g} mm; allowed range: '
                          f'{lo:.1f}-{hi:.1f} N.')
    if lo <= f_lo or hi >= f_hi and cond.fstart_n > f_hi:
        raise ConfigError(f'initial_force = {cond.fstart_n:g} N is outside the allowed range '
                          f'{lo:.1f}-{hi:.1f} N at mouth_opening = {mo:g} mm.')
    raise ConfigError(f'initial_force = {cond.fstart_n:g} N is below the bite force that the '
                      f'stretched closers\' passive force alone gives at mouth_opening = '
                      f'{mo:g} mm; allowed range: {lo:.1f}-{hi:.1f} N.')


def _opener(p, cond):
    return p[INDEX['opener_force']] if cond.opener_force_n is None else cond.opener_force_n
