"""
The jaw side of the rig: owns the model state and advances it block by block.

While the solenoid holds the lower bar the subject passes through exact static equilibria
(subject.Subject); after the release the model's forward dynamics run with
``model.integrator.step_block``, the device's Fresistance entering as the linearization the
device sent for the block (aux RESISTANCE_MODE = 1).

A threshold release is found by the device only after it has seen the block's samples, so
the simulator snapshots the state at every block start and can roll back to any sample of the
block: restore the snapshot and recompute up to that sample.  Recomputing is bitwise
identical to the first pass (same calls, same numbers), so a rollback changes nothing before
the release sample.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..model import layout as L
from ..model._jit import njit
from ..model.dynamics import evaluate, evaluate_into
from ..model.equilibrium import _OK as _STATIC_OK, _static_core
from ..model.integrator import step_block
from ..model.tooth_suspension import compression_at_force
from .config import DT_S, RIG_N_SUB
from .subject import RECRUITMENT_SLOTS, Phase, Subject


@dataclasses.dataclass(slots=True)    # slots: made per block
class Linearization:
    """Fresistance = f0 + dfdx (x - x0) + dfdv (v - v0) + dfdt (t_rel - t0) within a block."""

    f0_n: float = 0.0
    dfdx_n_m: float = 0.0
    dfdv_n_s_m: float = 0.0
    dfdt_n_s: float = 0.0
    x0_m: float = 0.0
    v0_m_s: float = 0.0
    t0_s: float = 0.0


@dataclasses.dataclass(slots=True)    # not frozen: made per block, never changed
class Snapshot:
    """Everything that decides what the next samples are."""

    n: int
    y: np.ndarray
    aux: np.ndarray
    phase: Phase
    phase_samples: int
    subject: Subject | None


class JawSimulator:
    """Model state y/aux at global sample ``n`` (time n * dt) and the subject driving it."""

    def __init__(self, params: np.ndarray, dt_s: float = DT_S, n_sub: int = RIG_N_SUB):
        self.p = np.ascontiguousarray(params, dtype=np.float64)
        self.dt_s = dt_s
        self.n_sub = n_sub
        self.n = 0
        self.y = np.zeros(L.N_STATE)
        self.aux = np.zeros(L.N_AUX)
        self.phase = Phase.REST
        self.phase_samples = 0   # samples already produced in the current phase
        self.subject: Subject | None = None
        self._dy = np.empty(L.N_STATE)
        self._where = (None, '')     # (subject, where its integration error happened)

    # --- sample 0 and the phase changes the device asks for -------------------------------
    def begin(self, subject: Subject) -> tuple[np.ndarray, np.ndarray]:
        """Put the jaw at rest under ``subject`` at sample 0; return its channels, recruitment."""
        self.subject = subject
        self.n = 0
        self._set_phase(Phase.REST)
        self.y, self.aux = subject.static(subject.force(Phase.REST, 0, 0.0)[0])
        out = np.empty((1, L.N_CHANNELS))
        evaluate(0.0, self.y, self.p, self.aux, self._dy, out[0])
        recruit = np.array([[self.aux[L.CLOSER_RECRUITMENT], self.aux[L.OPENER_RECRUITMENT]]])
        return out, recruit

    def start_trial(self, subject: Subject) -> None:
        """Let the subject start building up the bite from the next sample on."""
        self.subject = subject
        self._set_phase(Phase.LOADING)

    def relax(self) -> None:
        """
        End the trial: the bar is re-latched and the subject lowers the bite.

        The experimenter re-latches the bar at its held position; the jaw re-enters the
        static equilibria from the next sample (a jump in the trace that marks the end of the
        trial).
        """
        self._set_phase(Phase.RELAX)

    def release(self) -> None:
        """Let the solenoid release the lower bar at the current sample."""
        self.aux[L.RELEASED] = 1.0
        self.aux[L.T_RELEASE] = self.n * self.dt_s
        self.aux[L.RESISTANCE_MODE] = 1.0   # the device's block linearization from now on
        self._set_phase(Phase.RELEASED)

    def set_resistance(self, lin: Linearization) -> None:
        """Take the device's linearization of Fresistance for the next block."""
        a = self.aux
        a[L.RES_F0], a[L.RES_DFDX], a[L.RES_DFDV] = lin.f0_n, lin.dfdx_n_m, lin.dfdv_n_s_m
        a[L.RES_DFDT], a[L.RES_X0] = lin.dfdt_n_s, lin.x0_m
        a[L.RES_V0], a[L.RES_T0] = lin.v0_m_s, lin.t0_s

    def _set_phase(self, phase: Phase) -> None:
        self.phase = phase
        self.phase_samples = 0

    # --- advancing, snapshot, rollback -----------------------------------------------------
    def advance(self, n_steps: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """
        Produce samples n+1 .. n+n_steps.

        Returns (channel rows, subject phase per row, (closer, opener) recruitment per row).
        """
        out = np.empty((n_steps, L.N_CHANNELS))
        phases = np.empty(n_steps, dtype=np.uint8)
        recruit = np.empty((n_steps, 2))
        if self.phase == Phase.RELEASED:
            # t at the block start as n * dt (not accumulated): the same in every replay
            if self._where[0] is not self.subject:    # the label, once per trial
                self._where = (self.subject,
                               f' after the release in {self.subject.condition.label}')
            step_block(self.n * self.dt_s, self.y, self.dt_s, n_steps, self.n_sub, self.p,
                       self.aux, out, self._where[1])
            self.n += n_steps
            self.phase_samples += n_steps
            phases[:] = Phase.RELEASED
            recruit[:, 0] = self.aux[L.CLOSER_RECRUITMENT]
            recruit[:, 1] = self.aux[L.OPENER_RECRUITMENT]
            return out, phases, recruit
        # the held samples: the subject's bites and their static states in one compiled call
        # (per sample from Python, the static solve and its checks cost ~35 us, 20 x the
        # numbers themselves); bitwise the same as ``_advance_static``, which remains for
        # the sample whose bite cannot be held, to raise its error
        s = self.subject
        forces, phase, k = s.forces(self.phase, self.phase_samples, self.n, phases)
        y, aux = self.y.copy(), self.aux.copy()
        lo_f, hi_f = s.force_range_n
        bad = (_static_samples(self.p, self.n, self.dt_s, forces, s.f_start_n, s.f_op_n,
                               s.contact_mtu_m[0], s.contact_mtu_m[1], s.suspension_k_n_m,
                               s.flags, s.y_ref, s.aux_ref, y, aux, out, recruit)
               if lo_f <= forces.min() and forces.max() <= hi_f else 0)
        if bad >= 0:
            return self._advance_static(n_steps)
        self.y, self.aux = y, aux
        self.n += n_steps
        self.phase, self.phase_samples = phase, k
        return out, phases, recruit

    def _advance_static(self, n_steps: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``advance`` of held samples one by one (raises the subject's ConditionError)."""
        out = np.empty((n_steps, L.N_CHANNELS))
        phases = np.empty(n_steps, dtype=np.uint8)
        recruit = np.empty((n_steps, 2))
        for i in range(n_steps):
            self.n += 1
            t = self.n * self.dt_s
            phases[i] = self.phase
            self.phase_samples += 1
            f, nxt = self.subject.force(self.phase, self.phase_samples, t)
            self.y, self.aux = self.subject.static(f)
            evaluate(t, self.y, self.p, self.aux, self._dy, out[i])
            recruit[i, 0] = self.aux[L.CLOSER_RECRUITMENT]
            recruit[i, 1] = self.aux[L.OPENER_RECRUITMENT]
            if nxt != self.phase:
                self._set_phase(nxt)
        return out, phases, recruit

    def snapshot(self) -> Snapshot:
        """Return the state at the current sample, for a later rollback."""
        return Snapshot(self.n, self.y.copy(), self.aux.copy(), self.phase, self.phase_samples,
                        self.subject)

    def restore(self, snap: Snapshot) -> None:
        """Go back to a snapshot."""
        self.n = snap.n
        self.y = snap.y.copy()
        self.aux = snap.aux.copy()
        self.phase = snap.phase
        self.phase_samples = snap.phase_samples
        self.subject = snap.subject

    def rollback(self, snap: Snapshot, sample: int) -> None:
        """Return to the state at ``sample`` (snap.n <= sample <= n) by recomputing from snap."""
        if not (snap.n <= sample <= self.n):
            raise ValueError(f'cannot roll back to sample {sample}: the snapshot is at '
                             f'{snap.n} and the simulator at {self.n}')
        self.restore(snap)
        if sample > snap.n:
            self.advance(sample - snap.n)


@njit
def _static_samples(p, n0, dt, forces, f_start, f_op, lc_contact, lo_contact, k_ts, flags,
                    y_ref, aux_ref, y, aux, out, recruit):
    """
    Fill the held samples n0+1 .. of bite ``forces``: channels into ``out``, recruitments.

    Per sample what ``Subject.static`` and ``evaluate`` give (the same operations in the
    same order as ``equilibrium.static_state``); ``y`` and ``aux`` end as the last
    sample's.  Returns -1, or the first sample whose bite has no static state (the caller
    then raises its error from the Python path).
    """
    dy = np.empty(y.shape[0])
    tmp = np.empty(5)
    info = np.empty(2)
    y_f = np.empty(y.shape[0])
    aux_f = np.empty(aux.shape[0])
    for i in range(forces.shape[0]):
        f = forces[i]
        if f == f_start:
            y[:] = y_ref
            aux[:] = aux_ref
        else:
            y_f[:] = 0.0
            aux_f[:] = 0.0
            d0 = compression_at_force(f, k_ts)
            if _static_core(p, f, f_op, d0, lc_contact - d0, lo_contact + d0, flags, y_f,
                            aux_f, info) != _STATIC_OK:
                return i
            y[:] = y_f
            aux[:] = aux_ref
            for slot in RECRUITMENT_SLOTS:
                aux[slot] = aux_f[slot]
            y[L.MANDIBLE_POSITION] = (aux_f[L.SUSPENSION_PRECOMPRESSION]
                                      - aux_ref[L.SUSPENSION_PRECOMPRESSION])
        evaluate_into((n0 + i + 1) * dt, y, p, aux, dy, out[i], tmp)
        recruit[i, 0] = aux[L.CLOSER_RECRUITMENT]
        recruit[i, 1] = aux[L.OPENER_RECRUITMENT]
    return -1
