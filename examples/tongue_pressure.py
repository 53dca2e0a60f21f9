"""
A plug-in mechanism for the mismatch finder: tongue pressure on the mandible.

Not in the library.  After the release, the tongue (pushed against the lower incisors)
adds an opening force that builds up with a time constant.  It acts through the plug-in
hook ``tables``: an external force on the mandible as a function of time since release.

    synth --mechanism tongue_pressure --mechanism-file examples/tongue_pressure.py \
          --seed 1 --out /tmp/tongue
    diagnose /tmp/tongue --json /tmp/tongue.json --mechanism-file examples/tongue_pressure.py
"""

import numpy as np

from jaw_sim_pkg.mechanisms.base import Mechanism, MechanismParameter


class TonguePressure(Mechanism):
    name = 'tongue_pressure'
    summary = 'An opening force of the tongue on the mandible builds up after the release.'
    description = ('The tongue, pressed against the lingual side of the lower incisors, '
                   'resists the closing jaw with a force that rises after unloading.')
    literature = 'illustrative plug-in (see README, "Plug-in mechanisms")'
    parameters = (
        MechanismParameter('tongue_force_n', 'N', 0.0, 10.0, (1.0, 4.0), 'final force'),
        MechanismParameter('tongue_time_constant_s', 's', 0.001, 0.02, (0.003, 0.008),
                           'rise time constant'),
    )

    def tables(self, values, condition, t_s):
        """Return the opening force on the mandible [N] at times ``t_s`` from the release."""
        f = values['tongue_force_n'] * (1.0 - np.exp(-t_s / values['tongue_time_constant_s']))
        return {'force_n': f}
