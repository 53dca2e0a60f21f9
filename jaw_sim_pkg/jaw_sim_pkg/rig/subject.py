"""
The subject in the unloading device: builds up a bite, holds it, relaxes after the trial.

While the solenoid holds the lower bar nothing in the jaw moves faster than the subject's own
force build-up, so the jaw is taken to pass through a sequence of exact static equilibria
(``model.equilibrium.static_state``) at the momentary bite force: the closers' recruitment
ramps with the force until the bite reaches initial_force, then holds it.  A seeded
physiological tremor (8-12 Hz, off by default) can ride on the bite force.

All states are expressed in the frame of the trial's static bite at Fstart (mandible position
0 there), so the state at the release sample equals ``static_state(p, condition)`` exactly
whenever the bite force is exactly Fstart at that sample.
"""

from __future__ import annotations

import dataclasses
import enum
import math

import numpy as np

from ..model import layout as L
from ..model._jit import njit
from ..model.conditions import FSTART_RANGE_N, Condition
from ..model.equilibrium import (contact_muscle_lengths, highest_holdable_force_n,
                                 lowest_holdable_force_n, static_inputs, static_state)
from ..model.parameters import INDEX
from .config import DT_S


class Phase(enum.IntEnum):
    """What the subject (and so the jaw) does; the values are BarStateBlock.subject_phase."""

    REST = 0       # teeth on the bars, no recruitment: the stretched closers' passive force
    LOADING = 1    # recruitment ramps up the bite force towards initial_force
    HOLDING = 2    # holds initial_force (plus tremor) while the solenoid holds the bar
    RELEASED = 3   # after the release: forward dynamics, recruitment held constant
    RELAX = 4      # after the trial: the bite force ramps back down to rest


# aux slots that follow the momentary bite (recruitment and what depends on it); the others
# describe the trial's geometry at Fstart and stay those of the reference bite
RECRUITMENT_SLOTS = (L.CLOSER_RECRUITMENT, L.OPENER_RECRUITMENT, L.CLOSER_VMAX, L.OPENER_VMAX,
                     L.CLOSER_K, L.OPENER_K, L.CLOSER_TENDON_RIGID_LENGTH)

TREMOR_COMPONENTS = 5
TREMOR_BAND_HZ = (8.0, 12.0)   # physiological tremor of the jaw-closing muscles


class Subject:
    """One trial's subject: the bite force at each sample and the static jaw state it gives."""

    def __init__(self, params: np.ndarray, condition: Condition, ramp_rate_n_s: float,
                 tremor_rms_n: float = 0.0, seed: int = 0, trial_index: int = 1,
                 dt_s: float = DT_S):
        self.p = params
        self.condition = condition
        self.ramp_rate_n_s = float(ramp_rate_n_s)
        self.dt_s = dt_s
        self.f_start_n = float(condition.fstart_n)
        self.f_rest_n = lowest_holdable_force_n(params, condition)
        self.y_ref, self.aux_ref = static_state(params, condition)
        self.tremor_rms_n = float(tremor_rms_n)
        self.f_max_n = math.inf
        if self.tremor_rms_n > 0.0:
            # seeded per trial, so a rerun with the same seed shakes the same way
            rng = np.random.default_rng(np.random.SeedSequence([seed, 0x7e30, trial_index]))
            self._trem_f = rng.uniform(*TREMOR_BAND_HZ, TREMOR_COMPONENTS)
            self._trem_phi = rng.uniform(0.0, 2.0 * math.pi, TREMOR_COMPONENTS)
            self._trem_a = self.tremor_rms_n * math.sqrt(2.0 / TREMOR_COMPONENTS)
            self.f_max_n = highest_holdable_force_n(params, condition)
        self._cache_f = None
        self._cache = None
        # what ``static`` solves with at every bite but the force (``static_state``'s
        # inputs for this condition), for the compiled held samples (jaw_simulator)
        self.f_op_n, self.flags = static_inputs(params, condition)
        self.contact_mtu_m = contact_muscle_lengths(params, condition.mouth_opening_m)
        self.suspension_k_n_m = float(params[INDEX['tooth_suspension_stiffness']])
        self.force_range_n = FSTART_RANGE_N   # bites Condition.validate lets through

    def forces(self, phase: Phase, samples_in_phase: int, n: int, phases: np.ndarray):
        """
        Return the bites [N] of the next ``len(phases)`` samples n+1 .., as ``force`` would.

        Fills ``phases`` with each sample's phase; returns (forces, phase and samples in it
        after the last sample).  Without tremor in one compiled call.
        """
        forces = np.empty(len(phases))
        if self.tremor_rms_n <= 0.0:
            code, k = _ramp(int(phase), samples_in_phase, self.ramp_rate_n_s, self.dt_s,
                            self.f_rest_n, self.f_start_n, forces, phases)
            if code >= 0:
                return forces, Phase(code), k
        for i in range(len(phases)):
            n += 1
            phases[i] = phase
            samples_in_phase += 1
            forces[i], nxt = self.force(phase, samples_in_phase, n * self.dt_s)
            if nxt != phase:
                phase, samples_in_phase = nxt, 0
        return forces, phase, samples_in_phase

    def tremor_n(self, t_s: float) -> float:
        """Tremor force [N] at simulated time ``t_s`` (0 when off)."""
        if self.tremor_rms_n <= 0.0:
            return 0.0
        return self._trem_a * float(np.sum(np.sin(2.0 * math.pi * self._trem_f * t_s
                                                  + self._trem_phi)))

    def force(self, phase: Phase, samples_in_phase: int, t_s: float) -> tuple[float, Phase]:
        """
        Bite force [N] at the ``samples_in_phase``-th sample (1-based) of ``phase``.

        Returns the force and the phase of the next sample (LOADING turns into HOLDING after
        the sample at which the ramp reaches Fstart; RELAX into REST at the rest force).
        """
        ramp = self.ramp_rate_n_s * samples_in_phase * self.dt_s
        nxt = phase
        if phase == Phase.LOADING:
            f = self.f_rest_n + ramp
            if f >= self.f_start_n:
                f = self.f_start_n
                nxt = Phase.HOLDING
        elif phase == Phase.HOLDING:
            f = self.f_start_n
        elif phase == Phase.RELAX:
            f = self.f_start_n - ramp
            if f <= self.f_rest_n:
                f = self.f_rest_n
                nxt = Phase.REST
        elif phase == Phase.REST:
            f = self.f_rest_n
        else:
            raise ValueError(f'the subject holds no static bite in phase {phase.name}')
        if phase in (Phase.LOADING, Phase.HOLDING) and self.tremor_rms_n > 0.0:
            f = min(max(f + self.tremor_n(t_s), self.f_rest_n), self.f_max_n)
        return f, nxt

    def static(self, force_n: float) -> tuple[np.ndarray, np.ndarray]:
        """(state, aux) of the exact static bite at ``force_n`` in the trial's Fstart frame."""
        if force_n == self._cache_f:
            return self._cache[0].copy(), self._cache[1].copy()
        if force_n == self.f_start_n:
            y, aux = self.y_ref.copy(), self.aux_ref.copy()
        else:
            y_f, aux_f = static_state(self.p, dataclasses.replace(self.condition,
                                                                  fstart_n=force_n))
            y = y_f
            aux = self.aux_ref.copy()
            for slot in RECRUITMENT_SLOTS:
                aux[slot] = aux_f[slot]
            # the suspension is compressed less at a smaller bite: the incisors sit that much
            # further open than at the Fstart bite, which is the frame's zero
            y[L.MANDIBLE_POSITION] = (aux_f[L.SUSPENSION_PRECOMPRESSION]
                                      - self.aux_ref[L.SUSPENSION_PRECOMPRESSION])
        self._cache_f = force_n
        self._cache = (y, aux)
        return y.copy(), aux.copy()


_LOADING, _HOLDING, _RELAX, _REST = (int(Phase.LOADING), int(Phase.HOLDING), int(Phase.RELAX),
                                     int(Phase.REST))


@njit
def _ramp(phase, k, rate, dt, f_rest, f_start, forces, phases):
    """
    ``Subject.force`` without tremor over a block: (phase after it or -1, samples in it).

    -1: a phase without a static bite (the caller lets ``force`` raise its error).
    """
    for i in range(forces.shape[0]):
        phases[i] = phase
        k += 1
        ramp = rate * k * dt
        nxt = phase
        if phase == _LOADING:
            f = f_rest + ramp
            if f >= f_start:
                f = f_start
                nxt = _HOLDING
        elif phase == _HOLDING:
            f = f_start
        elif phase == _RELAX:
            f = f_start - ramp
            if f <= f_rest:
                f = f_rest
                nxt = _REST
        elif phase == _REST:
            f = f_rest
        else:
            return -1, k
        forces[i] = f
        if nxt != phase:
            phase = nxt
            k = 0
    return phase, k
