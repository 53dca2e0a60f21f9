"""
The bag's metadata records, written and read here.

'jaw_rig' is written alike by the recorder, experiment and synth; 'jaw_calibration' holds a
calibration trial's fixture.
"""

from __future__ import annotations

import json
import pathlib
import subprocess

import numpy as np

from .. import __version__, model
from ..model.calibration_trial import Fixture
from ..model.parameters import parameter_hash
from . import format as fmt


def software_version() -> str:
    """Package version plus the git commit of the source tree when there is one."""
    try:
        here = pathlib.Path(__file__).resolve().parent
        rev = subprocess.run(['git', 'describe', '--always', '--dirty'], cwd=here,
                             capture_output=True, text=True, timeout=5)
        if rev.returncode == 0 and rev.stdout.strip():
            return f'jaw_sim_pkg {__version__} ({rev.stdout.strip()})'
    except (OSError, subprocess.SubprocessError):
        pass
    return f'jaw_sim_pkg {__version__}'


def rig_metadata(cond: model.Condition, cli_values: dict, params=None, run_id: int = 0) -> dict:
    """
    Return the 'jaw_rig' record of a bag of ``cond`` run with ``params``.

    ``cli_values``: every rig parameter in CLI units (``RigConfig.cli_values()``), stored as
    ``config_json`` so that ``RigConfig.from_values(json.loads(...))`` rebuilds the run.
    The opener force is the true one, as the TrialCondition messages carry it.
    """
    p = model.defaults() if params is None else params
    out = {
        'software_version': software_version(),
        'parameter_hash': parameter_hash(p),
        'condition': cond.label,
        'initial_force_n': cond.fstart_n, 'mouth_opening_m': cond.mouth_opening_m,
        'travel_distance_m': cond.travel_m,
        'opener_force_n': fmt.opener_force_n(cond, p),
        'opener_force_pinned': cond.opener_force_n is not None,
        'free_jaw': cond.free_jaw,
        'config_json': json.dumps(cli_values, sort_keys=True),
    }
    if run_id:
        out['run_id'] = f'{run_id:016x}'
    return out


def calibration_from_metadata(metadata: dict) -> dict:
    """
    Registry slots a bag's recorder metadata fixes: the sensors the rig declared it used.

    The rig writes its configuration (``jaw_rig.config_json``); with ``noise`` off its sensors
    are exact, with it on the strain gauge is a first-order low-pass of ``gauge_bandwidth``
    with ``gauge_gain`` and ``gauge_offset``, as a lab's amplifier settings and calibration
    sheet would say.  A bag without that record (another rig) fixes nothing.
    """
    rec = metadata.get(fmt.METADATA_RIG, {}) if isinstance(metadata, dict) else {}
    try:
        cfg = json.loads(rec.get('config_json', ''))
    except (TypeError, ValueError):
        return {}
    if not isinstance(cfg, dict) or 'noise' not in cfg:
        return {}
    if not cfg['noise']:
        return {'strain_gauge_time_constant': 0.0, 'strain_gauge_gain': 1.0,
                'strain_gauge_offset': 0.0, 'position_sensor_delay': 0.0}
    try:
        bw = float(cfg['gauge_bandwidth'])
        return {'strain_gauge_time_constant': 1.0 / (2.0 * np.pi * bw) if bw > 0 else 0.0,
                'strain_gauge_gain': float(cfg.get('gauge_gain', 1.0)),
                'strain_gauge_offset': float(cfg.get('gauge_offset', 0.0)),
                'position_sensor_delay': 0.0}
    except (KeyError, TypeError, ValueError):
        return {}


def fixture_metadata(fixture: Fixture) -> dict:
    """Return the bag metadata record of a calibration trial's fixture (strings, SI)."""
    return {'preload_n': repr(float(fixture.preload_n)),
            'stiffness_n_m': repr(float(fixture.stiffness_n_m)),
            'mass_kg': repr(float(fixture.mass_kg)), 'travel_m': repr(float(fixture.travel_m))}


def fixture_from_metadata(metadata: dict) -> Fixture | None:
    """Return the calibration fixture a bag records (``METADATA_CALIBRATION``), or None."""
    rec = metadata.get(fmt.METADATA_CALIBRATION) if isinstance(metadata, dict) else None
    if not rec:
        return None
    try:
        return Fixture(float(rec['preload_n']), float(rec['stiffness_n_m']),
                       float(rec['mass_kg']), float(rec['travel_m']))
    except (KeyError, TypeError, ValueError):
        return None
