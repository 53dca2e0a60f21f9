"""Strain-gauge and position-sensor dynamics: filtering and lag of the recordings."""

from .base import Mechanism, registry_parameter


class SensorDynamics(Mechanism):
    name = 'sensor_dynamics'
    sets_registry = True
    kind = 'calibration'
    summary = ('The recordings were compared with the model as if the sensors were ideal; the '
               'strain-gauge amplifier low-passes the force and the position signal lags.')
    description = ('A strain-gauge bridge amplifier has a finite bandwidth (a first-order lag) '
                   'and a displacement transducer with its conditioning delays the signal, so '
                   'fast force drops look slower and later than they are.')
    literature = ('Doebelin, Measurement Systems (2004), ch. 3; Nagashima et al. (1997) set-up '
                  'as described by Slager et al. (1997)')
    parameters = (registry_parameter('strain_gauge_time_constant', (2e-4, 8e-4),
                                     'first-order lag of the force signal'),
                  registry_parameter('position_sensor_delay', (1e-4, 5e-4),
                                     'delay of the position signal'))
