"""Short-range stiffness of attached cross-bridges."""

from .base import Mechanism, registry_parameter


class ShortRangeStiffness(Mechanism):
    name = 'short_range_stiffness'
    sets_registry = True
    summary = ('Attached cross-bridges make active fibres stiff for the first fraction of a '
               'percent of a length change; the Hill model has no such elastic response.')
    description = ('At the start of a length change, attached cross-bridges are strained '
                   'elastically before they detach, so force changes far more steeply than the '
                   'force-velocity curve predicts, up to an elastic limit of about 1 % of the '
                   'fibre length.')
    literature = ('Rack and Westbury (1974), J. Physiol. 240:331-350; Miles and Wilkinson (1982) '
                  'as cited by Slager et al. (1997)')
    parameters = (registry_parameter('short_range_stiffness', (20.0, 120.0),
                                     'stiffness per unit recruitment and Fmax'),
                  registry_parameter('short_range_extent', (0.005, 0.02), 'elastic limit'))
