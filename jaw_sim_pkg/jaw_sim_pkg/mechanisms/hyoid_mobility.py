"""Hyoid-bone mobility: the openers' origin follows the jaw's closing."""

from .base import Mechanism, registry_parameter


class HyoidMobility(Mechanism):
    name = 'hyoid_mobility'
    sets_registry = True
    summary = ('The hyoid bone was held fixed; it moves up and forward as the mouth closes, so '
               'the openers stretch less and resist less.')
    description = ('The jaw-opening muscles (digastric, mylohyoid, geniohyoid) arise from the '
                   'hyoid bone, which the model fixes.  In reality the hyoid moves upward-forward '
                   'during closure, so the openers lengthen by only part of the jaw\'s travel and '
                   'their fibre velocities are lower.')
    literature = ('Thexton et al. (1981); Pancherz et al. (1986); discussed in Slager et al. '
                  '(1997), Discussion')
    parameters = (registry_parameter('hyoid_follow_fraction', (0.1, 0.5),
                                     'fraction of the closing the opener origin follows'),)
