"""
The device's calibration session of an experiment.

The lower bar released against known springs, no subject, before the subject bites (as a lab
characterises its device).

Each fixture of ``model.calibration_trial.DEFAULT_FIXTURES`` is released ``repeats`` times
through the experiment's device (the registry's constants) and its sensors (the rig's
settings: gauge bandwidth, gain, offset and noise, position noise and resolution), and
written as ``calibration_<fixture>_<r>.mcap`` beside the trial bags, each with its fixture
(``jaw_calibration`` record) and the sensor settings the rig declares.  The finder fits the
device and sensors to these first (``diagnosis.explain.calibrate_first``).  Written atomically
(``.part``, then renamed) and resumable: a bag already there is kept.
"""

from __future__ import annotations

import math
import os
import pathlib

import numpy as np

from ..diagnosis.bag_writer import SENSOR_SETTINGS, write_trial_bag
from ..diagnosis.dataset import TrialRecord
from ..diagnosis.predict import sensor_view
from ..model.calibration_trial import DEFAULT_FIXTURES, simulate_calibration
from ..model.conditions import Condition
from ..model.parameters import INDEX, REGISTRY, defaults

SAMPLE_DT_S = 1e-4


def sensor_parameters(cfg) -> np.ndarray:
    """Return the registry vector with the rig's sensors (``RigConfig.sensors``) in its slots."""
    p = defaults()
    s = cfg.sensors
    if cfg.noise:
        bw = float(s.gauge_bandwidth_hz)
        p[INDEX['strain_gauge_time_constant']] = 1.0 / (2.0 * math.pi * bw) if bw > 0 else 0.0
        p[INDEX['strain_gauge_gain']] = float(s.gauge_gain)
        p[INDEX['strain_gauge_offset']] = float(s.gauge_offset_n)
    else:
        p[INDEX['strain_gauge_time_constant']] = 0.0
        p[INDEX['strain_gauge_gain']] = 1.0
        p[INDEX['strain_gauge_offset']] = 0.0
    p[INDEX['position_sensor_delay']] = 0.0
    return p


def calibration_trials(cfg, repeats: int, seed: int) -> list[TrialRecord]:
    """Return the session's trials, seeded per fixture and repeat (the same on every rerun)."""
    p = sensor_parameters(cfg)
    s = cfg.sensors
    out = []
    for k, fx in enumerate(DEFAULT_FIXTURES):
        for r in range(1, repeats + 1):
            rng = np.random.default_rng([int(seed), 7001, k, r])
            t, f_true, x_true = simulate_calibration(fx, p, dt_s=SAMPLE_DT_S)
            f, x = sensor_view(t, f_true, x_true, p, SAMPLE_DT_S)
            if cfg.noise:
                f = f + s.gauge_noise_n * rng.standard_normal(f.size)
                x = x + s.position_noise_m * rng.standard_normal(x.size)
                if s.position_resolution_m > 0:
                    x = np.round(x / s.position_resolution_m) * s.position_resolution_m
            cond = Condition(fx.preload_n, REGISTRY['reference_mouth_opening'].value,
                             fx.travel_m)
            out.append(TrialRecord(cond, t, f, x, 'calibration', r, fixture=fx))
    return out


def bag_name(trial: TrialRecord) -> str:
    """Return the bag's file name: calibration_<fixture label>_<repeat>.mcap."""
    return f'calibration_{trial.fixture.label}_{trial.repeat}.mcap'


def record_session(out, cfg, repeats: int, seed: int) -> list[pathlib.Path]:
    """Write the session's bags into ``out`` (kept where already complete); their paths."""
    out = pathlib.Path(out)
    declared = {k: v for k, v in cfg.cli_values().items() if k in SENSOR_SETTINGS}
    paths = []
    for i, tr in enumerate(calibration_trials(cfg, repeats, seed)):
        path = out / bag_name(tr)
        if not path.exists():
            part = path.with_name(path.name + '.part')
            write_trial_bag(part, tr, i + 1, sensors=declared)
            os.replace(part, path)
        paths.append(path)
    return paths
