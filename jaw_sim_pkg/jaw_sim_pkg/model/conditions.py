"""Trial conditions, their allowed ranges, and the paper's experimental protocols."""

from __future__ import annotations

import dataclasses
import itertools

from .layout import ABLATIONS

# Range of validity of the lumped geometry: the paper simulated 24.5-33.5 mm; a few mm beyond
# keeps the openers off their insufficiency and the closers below their capacity.
MOUTH_OPENING_RANGE_M = (0.020, 0.038)
TRAVEL_RANGE_M = (0.0002, 0.012)
FSTART_RANGE_N = (1.0, 600.0)   # the closers' capacity at the opening is checked separately
OPENER_FORCE_RANGE_N = (0.5, 40.0)


class ConditionError(ValueError):
    """A trial condition outside what the model allows."""


@dataclasses.dataclass(frozen=True)
class Condition:
    """
    One unloading trial (SI units).

    The defaults are the paper's reference trial, and the rig's defaults too
    (``rig.config.SPECS`` takes them from here).
    """

    fstart_n: float = 100.0
    mouth_opening_m: float = 0.0335
    travel_m: float = 0.0037
    opener_force_n: float | None = None   # None: the registry's tuned Fopeners
    free_jaw: bool = False
    ablation: str | None = None           # one of layout.ABLATIONS, or None

    def validate(self) -> None:
        """Raise ConditionError naming the first value outside its range."""
        _in('initial force (Fstart)', self.fstart_n, FSTART_RANGE_N, 'N', 1.0)
        _in('mouth opening', self.mouth_opening_m, MOUTH_OPENING_RANGE_M, 'mm', 1e3)
        _in('travel distance', self.travel_m, TRAVEL_RANGE_M, 'mm', 1e3)
        if self.opener_force_n is not None:
            _in('opener force (Fopeners)', self.opener_force_n, OPENER_FORCE_RANGE_N, 'N', 1.0)
        if self.ablation is not None and self.ablation not in ABLATIONS:
            raise ConditionError(f'ablation {self.ablation!r} is unknown; allowed: '
                                 f'{", ".join(sorted(ABLATIONS))} or none')

    @property
    def label(self) -> str:
        """Return a short file-name-safe label, e.g. F100_MO33.5_TD3.7."""
        s = (f'F{self.fstart_n:g}_MO{self.mouth_opening_m * 1e3:g}'
             f'_TD{self.travel_m * 1e3:g}')
        if self.opener_force_n is not None:
            s += f'_FO{self.opener_force_n:g}'
        if self.free_jaw:
            s += '_free'
        if self.ablation:
            s += '_' + self.ablation
        return s


def _in(what, value, rng, unit, scale):
    lo, hi = rng
    if not (lo <= value <= hi):
        raise ConditionError(f'{what} = {value * scale:g} {unit} is outside the allowed range '
                             f'{lo * scale:g}-{hi * scale:g} {unit}')


FSTARTS_N = (40.0, 60.0, 80.0, 100.0)
MOUTH_OPENINGS_M = (0.0245, 0.0275, 0.0305, 0.0335)
TRAVELS_M = (0.0011, 0.0024, 0.0037)


def experiment_grid() -> list[Condition]:
    """Return the 48 conditions of Nagashima et al. (1997) as simulated in the paper."""
    return [Condition(f, mo, td) for f, mo, td in
            itertools.product(FSTARTS_N, MOUTH_OPENINGS_M, TRAVELS_M)]


FREE_JAW_FSTARTS_N = (40.0, 100.0, 200.0)
FREE_JAW_TRAVELS_M = (0.002, 0.004, 0.006, 0.008)


def free_jaw_grid(ablation: str | None = None, opener_force_n: float | None = None):
    """Return the free-jaw simulations of Fig. 9 (MO 33.5 mm)."""
    return [Condition(f, 0.0335, td, opener_force_n=opener_force_n, free_jaw=True,
                      ablation=ablation)
            for f, td in itertools.product(FREE_JAW_FSTARTS_N, FREE_JAW_TRAVELS_M)]
