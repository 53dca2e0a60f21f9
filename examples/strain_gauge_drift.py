"""
A plug-in with a sensor hook: the strain gauge's gain drifts after the release.

The unloading's shock warms and relaxes the strain-gauge bridge: its gain creeps up linearly
from the release on, so the recorded force reads high by a growing fraction.  The model and
the jaw are untouched; only the recording is.  Applied the same way by synthesis and by the
finder's prediction (``Mechanism.sensor``), after the device's own sensor model.

    synth --mechanism strain_gauge_drift \
          --mechanism-file examples/strain_gauge_drift.py --seed 1 --out /tmp/drift
"""

import numpy as np

from jaw_sim_pkg.mechanisms.base import Mechanism, MechanismParameter


class StrainGaugeDrift(Mechanism):
    name = 'strain_gauge_drift'
    kind = 'model-form'      # a sensor law the model lacks ('calibration' would not be named)
    summary = 'The strain gauge\'s gain creeps up after the release.'
    description = ('The strain-gauge bridge\'s gain drifts linearly with the time since the '
                   'release (thermal and mechanical creep after the load step).')
    literature = ('Doebelin, Measurement Systems (2004), ch. 11 (strain-gauge creep); '
                  'illustrative plug-in (issue 12)')
    parameters = (
        MechanismParameter('gauge_drift_per_s', '1/s', 0.0, 10.0, (0.5, 3.0),
                           'relative gain change per second after the release'),
    )

    def sensor(self, values, condition, t_s, force_n, position_m, trial=None, rng=None):
        """The recorded force times 1 + rate x (time since the release)."""
        gain = 1.0 + values['gauge_drift_per_s'] * np.clip(t_s, 0.0, None)
        return {'force_n': force_n * gain}
