"""
A test plug-in: a brief opening force pulse on the mandible at a fixed time after release.

Physics the library does not have (a transient contact, e.g. of the lower lip with the bite
plate): a Gaussian pulse of force centred ``pulse_time_s`` after the release.
"""

import numpy as np

from jaw_sim_pkg.mechanisms.base import Mechanism, MechanismParameter


class ContactPulse(Mechanism):
    name = 'contact_pulse'
    summary = 'A brief opening force pulse on the mandible at a fixed time after release.'
    description = 'A transient contact that pushes the mandible open for about a millisecond.'
    literature = 'test fixture'
    parameters = (
        MechanismParameter('pulse_force_n', 'N', 0.0, 30.0, (8.0, 20.0), 'peak force'),
        MechanismParameter('pulse_time_s', 's', 0.004, 0.012, (0.007, 0.007), 'centre time'),
        MechanismParameter('pulse_width_s', 's', 3e-4, 2e-3, (8e-4, 8e-4), 'width (SD)'),
    )

    def tables(self, values, condition, t_s):
        """Return the pulse [N] at times ``t_s`` from the release."""
        z = (t_s - values['pulse_time_s']) / values['pulse_width_s']
        return {'force_n': values['pulse_force_n'] * np.exp(-0.5 * z * z)}
