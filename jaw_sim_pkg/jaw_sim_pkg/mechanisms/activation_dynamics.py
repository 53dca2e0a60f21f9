"""Activation dynamics: recruitment that is not constant after the release."""

from .base import Mechanism, registry_parameter


class ActivationDynamics(Mechanism):
    name = 'activation_dynamics'
    sets_registry = True
    summary = ('Recruitment was kept constant; the closers\' active state decays from the '
               'release on (shortening deactivation, the subject letting go) with a time '
               'constant of milliseconds.')
    description = ('The active state of the closers follows the neural drive and the '
                   'mechanical history with first-order calcium dynamics: after the release it '
                   'falls without a reflex latency, so force is lost from the first milliseconds.')
    literature = ('Otten (1987a) calcium dynamics; Hatze (1977); Zajac (1989), Crit. Rev. Biomed. '
                  'Eng. 17:359-411')
    parameters = (registry_parameter('deactivation_depth', (0.1, 0.5), 'fractional drop'),
                  registry_parameter('deactivation_time_constant', (0.004, 0.02), 'time constant'))
