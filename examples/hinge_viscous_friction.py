"""
A plug-in with a state hook: viscous friction in the lower bar's hinge.

The lower bar turns on a hinge whose bearing grease brakes it in proportion to its velocity
(a force against the bar's travel, c x v_bar).  Not expressible as a time table: the force
follows the bar's actual velocity, which the mechanism changes.  A device effect outside the
calibrated device model (offset, magnet, vibration, end stop), so no physiological mechanism
should be named for it.

    synth --mechanism hinge_viscous_friction \
          --mechanism-file examples/hinge_viscous_friction.py --seed 1 --out /tmp/hinge
"""

from jaw_sim_pkg.mechanisms.base import Mechanism, MechanismParameter


def hinge_friction(t_s, y, m, q, out):
    """Viscous force on the lower bar [N], against its travel (y[3]: bar velocity, m/s)."""
    if t_s > 0.0:
        out[1] = q[0] * y[3]


class HingeViscousFriction(Mechanism):
    name = 'hinge_viscous_friction'
    kind = 'model-form'      # a device law the model lacks ('calibration' would not be named)
    summary = 'The lower bar\'s hinge brakes the bar in proportion to its velocity.'
    description = ('Grease in the bearing of the lower bar\'s hinge gives a viscous force '
                   'against the bar\'s travel, growing with its speed.')
    literature = 'illustrative plug-in (issue 12: a state-dependent force on the lower bar)'
    parameters = (
        MechanismParameter('hinge_damping_n_s_m', 'N s/m', 0.0, 100.0, (5.0, 30.0),
                           'viscous coefficient of the hinge'),
    )
    state_hook = staticmethod(hinge_friction)
    state_outputs = ('bar_force_n',)
