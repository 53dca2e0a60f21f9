"""
The library of candidate mechanisms (one file each, interface in ``base``).

``LIBRARY`` maps each name to an instance; ``get(name)`` looks one up and
``load_plugin(path)`` adds a user's.
"""

from .activation_dynamics import ActivationDynamics
from .base import KINDS, Mechanism, MechanismParameter, PluginError, load_plugin  # noqa: F401
from .eccentric_shape import EccentricShape
from .force_history import ForceHistory
from .hyoid_mobility import HyoidMobility
from .sarcomere_spread import SarcomereSpread
from .sensor_dynamics import SensorDynamics
from .short_range_stiffness import ShortRangeStiffness
from .tendon_toe_law import TendonToeLaw
from .unloading_reflex import UnloadingReflex
from .viscoelastic_suspension import ViscoelasticSuspension
from .vmax_recruitment import VmaxRecruitment

LIBRARY = {m.name: m for m in (HyoidMobility(), ForceHistory(), ShortRangeStiffness(),
                               UnloadingReflex(), ActivationDynamics(), SarcomereSpread(),
                               ViscoelasticSuspension(), SensorDynamics(), TendonToeLaw(),
                               EccentricShape(), VmaxRecruitment())}


def get(name: str) -> Mechanism:
    """Return the library mechanism called ``name`` (KeyError names the known ones)."""
    try:
        return LIBRARY[name]
    except KeyError:
        raise KeyError(f'unknown mechanism {name!r}; known: {", ".join(LIBRARY)}') from None
