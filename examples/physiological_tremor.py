"""
A plug-in acting during the hold and with a per-trial random part: physiological tremor.

The closers' drive carries a 10 Hz physiological tremor, felt as an oscillating force on the
mandible during the bite and the movement.  During the hold its phase is random from trial
to trial (a numpy Generator per trial in synthesis); the unloading resets it, so after the
release it is locked to the release.  It draws from its generator, so the finder predicts it
as the mean of 16 seeded draws per condition, hold phases included (examples/README.md).
Called without a generator it returns its mean behaviour: no hold part.

While held, the tremor's push is read by the strain gauge as bite force, so a condition's
held line is not the muscles' bite.  The hook acts in the hold, so the finder releases each
condition from its held line plus a release offset, a random effect with the spread the
tremor's draws imply (examples/README.md, "A hook acting in the hold").

    synth --mechanism physiological_tremor \
          --mechanism-file examples/physiological_tremor.py --seed 1 --out /tmp/tremor
"""

import math

import numpy as np

from jaw_sim_pkg.mechanisms.base import Mechanism, MechanismParameter


def tremor(t_s, y, m, q, out):
    """Tremor force on the mandible [N, opening positive]: q = (A, f, A_hold, phase_hold)."""
    if t_s < 0.0:
        # faded in over 3 ms from 9 ms before the release: the tremor of a bite already held
        w = min(1.0, max(0.0, (t_s + 0.009) / 0.003))
        out[0] = w * q[2] * math.sin(2.0 * math.pi * q[1] * t_s + q[3])
    else:
        out[0] = q[0] * math.sin(2.0 * math.pi * q[1] * t_s)


class PhysiologicalTremor(Mechanism):
    name = 'physiological_tremor'
    summary = ('A 10 Hz physiological tremor moves the jaw during the bite and, reset by the '
               'unloading, during the movement.')
    description = ('The closers\' motor units fire with a physiological tremor near 10 Hz; '
                   'the bite force oscillates while held, and the unloading resets the '
                   'oscillation, which then continues phase-locked to the release.')
    literature = ('Junge et al. (1998) on jaw tremor; Lakie et al. on tremor phase reset; '
                  'illustrative plug-in (issue 12)')
    parameters = (
        MechanismParameter('tremor_force_n', 'N', 0.0, 3.0, (0.2, 1.0), 'force amplitude'),
    )
    # not fitted: over the 10-20 ms of a movement a 6-14 Hz sine is nearly a ramp, whose
    # slope amplitude and frequency would share (a fit could not tell them apart)
    frequency_hz = 10.0
    state_hook = staticmethod(tremor)
    state_outputs = ('mandible_force_n',)

    def hook_values(self, values, condition, trial=None, rng=None):
        """(A, f, hold amplitude, hold phase): the hold's phase drawn per trial, else no hold."""
        a, f = values['tremor_force_n'], self.frequency_hz
        if rng is None:         # the mean behaviour: a random-phase oscillation averages out
            return np.array([a, f, 0.0, 0.0])
        return np.array([a, f, a, rng.uniform(0.0, 2.0 * math.pi)])
