"""
Forward-dynamic model of the human jaw in unloading experiments (Slager et al. 1997).

Pure numpy/scipy/numba: this package never imports rclpy.  The rig's nodes, the analysis and
the fitting all call it.
"""

from . import layout  # noqa: F401
from .conditions import Condition, ConditionError, experiment_grid, free_jaw_grid  # noqa: F401
from .equilibrium import static_state  # noqa: F401
from .parameters import REGISTRY, defaults, make  # noqa: F401
from .simulate import SimulatedTrial, simulate, simulate_batch  # noqa: F401
