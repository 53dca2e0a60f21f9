"""
An out-of-library plug-in: a sticking lower-bar guide that brakes the jaw for a while.

The lower bar's guide catches for a few milliseconds after the release (a dry-friction patch
on its rail), which the jaw feels through the bite as a closing-opposing force on the
mandible.  A device fault, not physiology: no physiological mechanism should be named.

    synth --mechanism bar_friction_step --mechanism-file examples/bar_friction_step.py \
          --seed 1 --out /tmp/friction
"""

from jaw_sim_pkg.mechanisms.base import Mechanism, MechanismParameter


class BarFrictionStep(Mechanism):
    name = 'bar_friction_step'
    summary = 'A friction patch of the lower bar\'s guide brakes the jaw between two times.'
    description = 'A dry-friction patch on the bar\'s rail, passed a few ms after the release.'
    literature = 'illustrative plug-in (blind benchmark, family f)'
    parameters = (
        MechanismParameter('patch_force_n', 'N', 0.0, 20.0, (3.0, 10.0), 'friction force'),
        MechanismParameter('patch_start_s', 's', 0.002, 0.01, (0.004, 0.004), 'onset'),
        MechanismParameter('patch_length_s', 's', 0.001, 0.01, (0.003, 0.003), 'duration'),
    )

    def tables(self, values, condition, t_s):
        """Return the opening force on the mandible [N] at times ``t_s`` [s] from the release."""
        a = values['patch_start_s']
        on = (t_s >= a) & (t_s <= a + values['patch_length_s'])
        return {'force_n': values['patch_force_n'] * on.astype(float)}
