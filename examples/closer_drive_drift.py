"""
An out-of-library plug-in for the finder's blind benchmark: a closer drive drifting in time.

After the release the subject's drive to the closers does not stay constant but drifts
linearly (a slow voluntary let-go, no reflex latency, no exponential time constant): the
closers' recruitment is multiplied by 1 - drift_rate t.  None of the library's mechanisms
has this shape; the finder must not name one of them with confidence.

    synth --mechanism closer_drive_drift --mechanism-file examples/closer_drive_drift.py \
          --seed 1 --out /tmp/drift
"""

import numpy as np

from jaw_sim_pkg.mechanisms.base import Mechanism, MechanismParameter


class CloserDriveDrift(Mechanism):
    name = 'closer_drive_drift'
    summary = 'The closers\' drive drifts down linearly in time after the release.'
    description = ('A voluntary let-go of the bite that starts with the release and lowers '
                   'the closers\' recruitment at a constant rate.')
    literature = 'illustrative plug-in (blind benchmark, family f)'
    parameters = (MechanismParameter('drift_rate_per_s', '1/s', 0.0, 20.0, (3.0, 12.0),
                                     'fractional loss of closer recruitment per second'),)

    def tables(self, values, condition, t_s):
        """Return the closer recruitment multiplier at times ``t_s`` [s] from the release."""
        return {'closer_gain': np.clip(1.0 - values['drift_rate_per_s'] * t_s, 0.0, 1.0)}
