"""
The scalar kernel run from its Python bodies, so that wrappers see every call (benchmarks).

Compiled, the integrator's functions call each other inside machine code: a wrapper put on
``integrator.f`` is never seen by a compiled ``radau_step``.  ``interpreted`` swaps the
functions that call other pieces (the containers) for their Python bodies, which look their
callees up in the module at each call, and lets the caller wrap any piece.  The leaves (the
right-hand side, the recorded channels, the LU pieces) stay compiled under their wrappers, so
a counted run costs a Python call per leaf call, not an interpreted model.

Used by ``bench/flops.py`` (evaluation counts against the flop limit) and
``bench/kernel_profile.py`` (where a step's time goes); the one place that knows which pieces
call which.
"""

from __future__ import annotations

import contextlib
import importlib
from collections.abc import Callable

from . import integrator

# the module, not the function ``model.simulate`` that the package exports under its name
simulate = importlib.import_module(f'{__package__}.simulate')

# integrator functions whose bodies call the other pieces: run from Python under a count
CONTAINERS = ('jacobian', 'radau_step', '_solve_collocation', 'advance')
# the pieces they call, compiled (wrapped or not; ``_newton_matrix`` calls ``_lu_factor``
# inside machine code)
LEAVES = ('f', 'record', '_newton_matrix', '_lu_solve')
# simulate's own names of integrator pieces (imported by name, so swapped there too)
SIMULATE_NAMES = ('record', 'advance')


@contextlib.contextmanager
def interpreted(wrappers: dict[str, Callable[[Callable], Callable]] | None = None):
    """
    Run the scalar kernel from its Python bodies inside the block, with pieces wrapped.

    ``wrappers`` maps a piece's name (``CONTAINERS`` or ``LEAVES``) to a function that takes
    the piece (a container's Python body, a leaf compiled) and returns what runs in its place
    (typically it counts and calls the piece).  Everything is restored on exit, also after
    an exception.
    """
    wrappers = dict(wrappers or {})
    unknown = set(wrappers) - set(CONTAINERS) - set(LEAVES)
    if unknown:
        raise ValueError(f'not a kernel piece: {", ".join(sorted(unknown))}; '
                         f'pieces: {", ".join(CONTAINERS + LEAVES)}')
    saved = {k: getattr(integrator, k) for k in CONTAINERS + LEAVES}
    saved_sim = {k: getattr(simulate, k) for k in SIMULATE_NAMES}
    try:
        for name in CONTAINERS + LEAVES:
            piece = saved[name].py_func if name in CONTAINERS else saved[name]
            setattr(integrator, name, wrappers[name](piece) if name in wrappers else piece)
        for name in SIMULATE_NAMES:
            setattr(simulate, name, getattr(integrator, name))
        yield
    finally:
        for k, v in saved.items():
            setattr(integrator, k, v)
        for k, v in saved_sim.items():
            setattr(simulate, k, v)
