"""Another force-strain law of the tendinous sheets: a shorter toe than the paper's exponential."""

from .base import Mechanism, registry_parameter


class TendonToeLaw(Mechanism):
    name = 'tendon_toe_law'
    sets_registry = True
    kind = 'model-form'
    summary = ('The tendinous sheets followed an exponential force-strain law; their toe region '
               'is shorter, the curve closer to linear over most of the strain.')
    description = ('Tendon and aponeurosis are nonlinear at low strain (the toe, where crimped '
                   'collagen straightens) and nearly linear beyond it; how much of the strain up '
                   'to Fmax lies in the toe differs between tissues and measurements, so the '
                   'paper\'s purely exponential sheet is one choice among several.  The sheet '
                   'still carries Fmax at the same strain.')
    literature = ('Zajac (1989), Crit. Rev. Biomed. Eng. 17:359-411; Maganaris and Paul (1999), '
                  'J. Physiol. 521:307-313; Otten (1988)')
    parameters = (registry_parameter('tendon_linear_fraction', (0.2, 0.8),
                                     'share of the linear term in the force-strain law'),)
