"""Another shape of the eccentric (lengthening) branch of the force-velocity relation."""

from .base import Mechanism, registry_parameter


class EccentricShape(Mechanism):
    name = 'eccentric_shape'
    sets_registry = True
    kind = 'model-form'
    summary = ('The eccentric branch of the force-velocity relation was reconstructed with one '
               'asymptote and slope; the lengthening openers resist with another shape.')
    description = ('The paper gives no numbers for the lengthening branch of Hill\'s relation; '
                   'measured eccentric force asymptotes range from 1.1 to 1.8 times the '
                   'isometric force and the slope at zero velocity from about 2 to 6 times the '
                   'concentric one, so the openers\' braking during the jaw\'s closing differs '
                   'with that choice.')
    literature = ('Katz (1939), J. Physiol. 96:45-64; Otten (1987a); Lombardi and Piazzesi '
                  '(1990), J. Physiol. 431:141-171')
    parameters = (
        registry_parameter('fv_eccentric_asymptote', (1.2, 1.7),
                           'force asymptote of the eccentric branch'),
        registry_parameter('fv_eccentric_slope_ratio', (1.5, 5.0),
                           'eccentric slope at v = 0 over the concentric slope'))
