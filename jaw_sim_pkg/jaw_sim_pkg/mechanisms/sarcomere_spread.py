"""Gaussian spread of sarcomere length: a flattened force-length curve."""

from .base import Mechanism, registry_parameter


class SarcomereSpread(Mechanism):
    name = 'sarcomere_spread'
    sets_registry = True
    summary = ('All sarcomeres were given one length; a normal spread among parallel fibres '
               'flattens and widens the active force-length curve.')
    description = ('Sarcomere lengths differ among and along fibres, so the muscle\'s '
                   'force-length curve is an average of shifted curves: flatter at the top and '
                   'wider at the flanks, which changes the force gained or lost with length.')
    literature = ('Otten (1987b) sarcomere model; Walker and Schrodt (1974); Slager et al. '
                  '(1997) Appendix, Fig. A1')
    parameters = (registry_parameter('sarcomere_length_spread', (0.05, 0.15),
                                     'relative SD of sarcomere length'),)
