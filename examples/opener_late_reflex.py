"""
An out-of-library plug-in: an opener reflex that acts late, in the hardest wide bites only.

A stretch reflex of the openers (jaw-opening muscles are stretched as the jaw closes) that
raises their recruitment after a long latency, and only at the wide mouth opening (>= 30 mm,
where the openers start short) with a bite of 90 N or more: an effect acting in a few
conditions and late in the movement.  The
finder must locate it in those conditions and after its latency, not before.

    synth --mechanism opener_late_reflex --mechanism-file examples/opener_late_reflex.py \
          --seed 1 --out /tmp/opener
"""

import numpy as np

from jaw_sim_pkg.mechanisms.base import Mechanism, MechanismParameter


class OpenerLateReflex(Mechanism):
    name = 'opener_late_reflex'
    summary = ('The openers\' recruitment rises after a long latency in the hardest wide bites '
               'only.')
    description = ('A late stretch reflex of the jaw openers, present when they are short '
                   '(wide mouth opening), that brakes the closing jaw.')
    literature = 'illustrative plug-in (blind benchmark, family f)'
    parameters = (
        MechanismParameter('opener_reflex_gain', '1', 0.0, 6.0, (1.0, 4.0),
                           'added multiple of the opener recruitment'),
        MechanismParameter('opener_reflex_latency_s', 's', 0.008, 0.03, (0.012, 0.012),
                           'latency'),
    )

    def tables(self, values, condition, t_s):
        """Return the opener recruitment multiplier at times ``t_s`` [s] from the release."""
        if condition.mouth_opening_m < 0.03 or condition.fstart_n < 90.0:
            return None
        on = np.clip((t_s - values['opener_reflex_latency_s']) / 0.003, 0.0, 1.0)
        return {'opener_gain': 1.0 + values['opener_reflex_gain'] * on}
