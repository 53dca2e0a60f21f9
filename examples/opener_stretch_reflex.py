"""
A plug-in with a state hook: an opener reflex driven by the openers' actual stretch.

As the jaw closes after the release, the openers (jaw depressors) are stretched and their
muscle spindles raise the openers' recruitment in proportion to the fibres' stretch beyond
their length in the static bite (a short-latency stretch reflex, idealized as immediate).
A time table cannot say this: the stretch is what the mechanism itself changes.

    synth --mechanism opener_stretch_reflex \
          --mechanism-file examples/opener_stretch_reflex.py --seed 1 --out /tmp/stretch
"""

from jaw_sim_pkg.mechanisms.base import Mechanism, MechanismParameter


def stretch_reflex(t_s, y, m, q, out):
    """Opener recruitment multiplier: 1 + gain x stretch [mm] of the opener fibres."""
    stretch_mm = (y[6] - m[8]) * 1e3       # opener fibre length minus its static length
    if t_s > 0.0 and stretch_mm > 0.0:
        out[3] = 1.0 + q[0] * stretch_mm


class OpenerStretchReflex(Mechanism):
    name = 'opener_stretch_reflex'
    summary = ('The openers\' recruitment rises with their stretch as the jaw closes (a '
               'stretch reflex).')
    description = ('Muscle spindles of the jaw openers, stretched by the closing jaw, excite '
                   'the openers\' motoneurons; their recruitment grows with the stretch.')
    literature = ('Lund and Olsson (1983) on jaw-opener reflexes; illustrative plug-in '
                  '(issue 12)')
    parameters = (
        MechanismParameter('opener_stretch_gain_per_mm', '1/mm', 0.0, 3.0, (0.2, 1.0),
                           'added multiple of the opener recruitment per mm of stretch'),
    )
    state_hook = staticmethod(stretch_reflex)
    state_outputs = ('opener_gain',)
