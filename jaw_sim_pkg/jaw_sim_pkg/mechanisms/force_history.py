"""History-dependent force: depression after shortening, enhancement after stretch."""

from .base import Mechanism, registry_parameter


class ForceHistory(Mechanism):
    name = 'force_history'
    sets_registry = True
    summary = ('Active force was taken as history-free (Hill); after shortening it is '
               'depressed and after stretch enhanced beyond the force-length-velocity value.')
    description = ('Muscle fibres that shorten while active produce less force than the '
                   'isometric force at the new length (force depression), and fibres stretched '
                   'while active produce more (residual force enhancement).  The closers shorten '
                   'and the openers are stretched after unloading.')
    literature = ('Abbott and Aubert (1952); Edman et al. (1978); Herzog (2004), J. Biomech. '
                  '37:779-786; Slager et al. (1997) Discussion ("not history dependent")')
    parameters = (
        registry_parameter('force_depression', (0.5, 2.5),
                           'fraction of active force lost per optimal length shortened'),
        registry_parameter('force_enhancement', (0.5, 3.0),
                           'fraction of active force gained per optimal length stretched'))
