"""The bag's 'jaw_rig' metadata record, written alike by the recorder, experiment and synth."""

from __future__ import annotations

import json
import pathlib
import subprocess

from .. import __version__, model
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
