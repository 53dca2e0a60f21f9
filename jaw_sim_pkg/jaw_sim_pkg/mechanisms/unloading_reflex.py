"""The closers' unloading reflex: a drop of activation after a latency."""

from .base import Mechanism, registry_parameter


class UnloadingReflex(Mechanism):
    name = 'unloading_reflex'
    sets_registry = True
    summary = ('Recruitment was kept constant; the closers\' silent period after unloading '
               'lowers it after a reflex latency.')
    description = ('Sudden unloading of the jaw evokes an inhibition of the closing muscles '
                   '(the unloading reflex, silent period in the EMG) after a latency of roughly '
                   '10-20 ms, lowering their recruitment late in the movement.')
    literature = ('Hannam et al. (1968); Lamarre and Lund (1975); Miles and Wilkinson (1982); '
                  'Van Willigen et al. (1997)')
    parameters = (registry_parameter('reflex_depth', (0.2, 0.7), 'fractional drop'),
                  registry_parameter('reflex_latency', (0.008, 0.014), 'latency'))
    fixed = {'reflex_time_constant': 0.003}
