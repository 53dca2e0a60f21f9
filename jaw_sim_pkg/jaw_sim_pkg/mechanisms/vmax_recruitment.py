"""Another dependence of the maximal shortening velocity on recruitment."""

from .base import Mechanism, registry_parameter


class VmaxRecruitment(Mechanism):
    name = 'vmax_recruitment'
    sets_registry = True
    kind = 'model-form'
    summary = ('Vmax was scaled with recruitment by one reconstructed relation; the '
               'partially recruited closers shorten at another fraction of their full Vmax.')
    description = ('The shortening velocity a partially activated muscle attains depends on '
                   'recruitment (Julian and Moss 1981); the paper took the relation from Otten '
                   '(1987a) without giving it, so its floor (the velocity fraction at vanishing '
                   'recruitment) is a model-form choice.')
    literature = ('Julian and Moss (1981); Otten (1987a); Chow and Darling (1999), J. Biomech. '
                  '32:11-18')
    parameters = (registry_parameter('vmax_recruitment_floor', (0.1, 0.9),
                                     'Vmax fraction at vanishing recruitment'),)
