"""Viscoelastic tooth suspension (periodontal ligament)."""

from .base import Mechanism, registry_parameter


class ViscoelasticSuspension(Mechanism):
    name = 'viscoelastic_suspension'
    sets_registry = True
    kind = 'model-form'
    summary = ('The tooth suspension was a pure spring; the periodontal ligament is '
               'viscoelastic and damps the mandible-bar oscillation.')
    description = ('The periodontal ligament that suspends the teeth is a fluid-filled fibrous '
                   'tissue: its force depends on the rate of compression, so the ringing '
                   'between mandible and lower bar after unloading dies out within a few cycles.')
    literature = ('Picton (1965); Parfitt (1960); Natali et al. (2004), J. Biomech. 37:1171 '
                  '(PDL viscoelasticity)')
    parameters = (registry_parameter('tooth_suspension_damping', (40.0, 250.0),
                                     'viscous damping of the suspension'),)
