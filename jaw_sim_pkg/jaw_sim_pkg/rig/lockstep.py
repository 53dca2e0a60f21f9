"""
The lockstep coupling of jaw simulator and unloading device: one exchange per block.

Protocol (the ROS nodes carry exactly these records as BarStateBlock / ResistanceBlock):

1. The simulator sends the samples of block b (``BarBlock``: the samples first_sample ..
   first_sample + steps - 1, each at time sample * 0.1 ms).  Block 0 is sample 0 alone.
2. The device runs its sensors and its solenoid over the samples in order and answers with a
   ``ResistanceReply`` for block b + 1.  When it decides something at a sample j of block b
   (threshold release, trial done, trial start) it stops at j, and the reply carries
   ``rollback_sample = j`` and the command; the samples after j are void.  Commands from the
   services (arm, release, start trial) take effect at the block boundary, i.e. at the last
   sample before block b (``first_sample - 1``).
3. The simulator rolls back to rollback_sample (snapshot at the block start, recomputed up
   to j: bitwise the same samples), applies the command, publishes the final samples, takes
   the reply's Fresistance linearization and integrates block b + 1 of ``steps`` steps.

Held blocks are ``block_steps`` long (10 = 1 ms): the bar does not move, nothing needs
linearizing.  After the release the device asks for ``released_block_steps`` (default 1 =
0.1 ms): the magnet's remnant field decays within a step or so and the end-stop force grows
with the penetration to the power 1.5; linearized over 1 ms blocks the trace is off by tens of
newtons, over 0.1 ms by well under one (tests/test_rig_core.py has the numbers).  The released
phase is only ~25 ms, so the finer exchange costs ~250 round trips per trial.

Nothing here reads a wall clock, so ``run_offline`` (both sides in-process) and the ROS rig
produce the same numbers whenever they see the same commands at the same samples.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import threading
import time
import typing

import numpy as np

from .. import model
from ..model import layout as L
from ..model.integrator import hermite_crossing
from ..model.parameters import defaults
from .config import DT_S, ConfigError, RigConfig
from ..recording.format import EventKind
from .device_model import (SENSE_TO_END, SENSE_TO_REST, SENSE_TO_TRIGGER, CommandRejected,
                           DeviceParams, PositionSensor, ResistanceModel, Solenoid,
                           SolenoidMachine, StrainGauge, ThresholdOutOfRange, sense_block)
from .jaw_simulator import JawSimulator, Linearization
from .subject import Phase, Subject

_CH_X = L.CH['lower_bar_position_m']
_CH_V = L.CH['lower_bar_velocity_m_s']
_CH_F = L.CH['f_output_n']
_CH_XM = L.CH['mandible_position_m']
_CH_VM = L.CH['mandible_velocity_m_s']
_BAR_CHANNELS = [_CH_X, _CH_V, _CH_F, _CH_XM, _CH_VM]    # BarBlock's arrays, in order
_HELD_PHASES = (Phase.LOADING, Phase.HOLDING)
_PHASE_OF = tuple({int(p): p for p in Phase}.get(k) for k in range(256))   # uint8 -> Phase
_HELD_PHASE_CODES = np.array(_HELD_PHASES, np.uint8)


class TrialState(enum.Enum):
    """Where the device stands in its trial cycle."""

    BETWEEN = 'between'      # no trial runs: before the first one, or after TRIAL_DONE
    STARTING = 'starting'    # LOADING is out; the trial's first block is not taken yet
    RUNNING = 'running'      # the trial's blocks are coming in (hold, release, flight)


class LastSample(typing.NamedTuple):
    """The last simulator sample the device took (SI), with the gauge's reading of it."""

    n: int                   # global sample index
    x_m: float               # lower-bar position
    v_m_s: float             # lower-bar velocity
    f_n: float               # true bite force (f_output)
    measured_n: float        # the strain gauge's last reading
    xm_m: float              # mandible position
    vm_m_s: float            # mandible velocity
    phase: Phase             # the subject's phase


class Command(enum.IntEnum):
    """What a ResistanceReply tells the simulator to do at rollback_sample."""

    NONE = 0
    START_TRIAL = 1   # the subject starts loading after rollback_sample
    RELEASE = 2       # the solenoid releases the bar at rollback_sample
    RELAX = 3         # trial done at rollback_sample: bar re-latched, subject relaxes
    STOP = 4          # last trial done at rollback_sample: no further block


@dataclasses.dataclass(slots=True)    # slots: made per block
class BarBlock:
    """Simulator -> device: the samples of one block (SI)."""

    block_index: int
    first_sample: int
    trial_index: int
    x_m: np.ndarray          # lower-bar position per sample
    v_m_s: np.ndarray        # lower-bar velocity
    f_n: np.ndarray          # bite force (f_output)
    xm_m: np.ndarray         # mandible position
    vm_m_s: np.ndarray       # mandible velocity
    phase: np.ndarray        # subject.Phase per sample (uint8)

    @property
    def steps(self) -> int:
        return len(self.x_m)


@dataclasses.dataclass(slots=True)    # slots: made per block
class ResistanceReply:
    """Device -> simulator: what to do with block b and how the device resists in b + 1."""

    block_index: int                 # the block this reply's linearization applies to (b + 1)
    steps: int                       # its number of steps
    holding: bool                    # the solenoid holds the bar during that block
    lin: Linearization
    rollback_sample: int = -1        # -1: keep all of block b; else the sample to return to
    command: Command = Command.NONE
    trial_index: int = 0
    condition: model.Condition | None = None   # with START_TRIAL


@dataclasses.dataclass(frozen=True)
class Event:
    """A trial event (TrialEvent)."""

    kind: EventKind
    trial_index: int
    sample: int            # the sample at which it took effect
    value: float
    detail: str
    by_service: bool = False


class DeviceOutput:
    """
    What the device publishes for one block: sensor samples and events.

    The samples are arrays (``size`` of them once ``finish`` has run): the held samples are
    written by the compiled sensor block, the released ones one by one.
    """

    __slots__ = ('sample', 'counter', 'force_n', 'bridge_mv_v', 'position_m', 'resistance',
                 'holding', 'events', 'size')

    def __init__(self, capacity: int = 0):
        self.sample = np.empty(capacity, np.int64)      # global sample index
        self.counter = np.empty(capacity, np.int64)     # running sensor sample counter
        self.force_n = np.empty(capacity)
        self.bridge_mv_v = np.empty(capacity)
        self.position_m = np.empty(capacity)
        self.resistance = np.empty((capacity, 5))       # 5 components per sample
        self.holding = np.empty(capacity, bool)
        self.events = []
        self.size = 0

    def add(self, n, counter, force_n, bridge_mv_v, position_m, holding, resistance):
        """Append one sensor sample."""
        k = self.size
        self.sample[k] = n
        self.counter[k] = counter
        self.force_n[k] = force_n
        self.bridge_mv_v[k] = bridge_mv_v
        self.position_m[k] = position_m
        self.holding[k] = holding
        self.resistance[k] = resistance
        self.size = k + 1

    def finish(self) -> 'DeviceOutput':
        """Cut the arrays to the samples written."""
        k = self.size
        for name in ('sample', 'counter', 'force_n', 'bridge_mv_v', 'position_m',
                     'resistance', 'holding'):
            setattr(self, name, getattr(self, name)[:k])
        return self


@dataclasses.dataclass(slots=True)    # slots: made per block
class FinalSamples:
    """Simulator samples that no rollback can change any more (to publish as JawState)."""

    first_sample: int
    rows: np.ndarray         # len x layout.N_CHANNELS
    phase: np.ndarray
    trial_index: int
    recruitment: np.ndarray  # len x 2: closer, opener


def _params(params):
    return defaults() if params is None else np.ascontiguousarray(params, dtype=np.float64)


def make_subject(config: RigConfig, params, condition: model.Condition, trial_index: int):
    return Subject(params, condition, config.ramp_rate_n_s, config.tremor_n, config.seed,
                   trial_index)


class SimulatorEndpoint:
    """The simulator's side of the protocol (the simulator node is a thin adapter over it)."""

    def __init__(self, config: RigConfig, params=None):
        self.config = config
        self.p = _params(params)
        self.sim = JawSimulator(self.p)
        self.block_index = 0
        self.trial_index = 0
        self.finished = False
        self._pending: FinalSamples | None = None
        self._snap = None

    def first_block(self) -> BarBlock:
        """Sample 0: the subject at rest under the configured condition."""
        rows, recruit = self.sim.begin(make_subject(self.config, self.p,
                                                    self.config.condition(), 0))
        self._snap = self.sim.snapshot()
        self._pending = FinalSamples(0, rows, np.array([Phase.REST], np.uint8), 0, recruit)
        return self._bar_block(self._pending)

    def on_resistance(self, r: ResistanceReply) -> tuple[FinalSamples, BarBlock | None]:
        """Finish block b as the device says and integrate block b + 1."""
        pend = self._pending
        if r.rollback_sample >= 0:
            keep = r.rollback_sample - pend.first_sample + 1
            if not (0 <= keep <= len(pend.rows)) or r.rollback_sample < self._snap.n:
                raise ValueError(f'rollback to sample {r.rollback_sample} is outside block '
                                 f'{self.block_index} (samples {pend.first_sample}.. '
                                 f'{pend.first_sample + len(pend.rows) - 1})')
            self.sim.rollback(self._snap, r.rollback_sample)
            pend = FinalSamples(pend.first_sample, pend.rows[:keep], pend.phase[:keep],
                                pend.trial_index, pend.recruitment[:keep])
        if r.command == Command.START_TRIAL:
            self.trial_index = r.trial_index
            self.sim.start_trial(make_subject(self.config, self.p, r.condition, r.trial_index))
        elif r.command == Command.RELEASE:
            self.sim.release()
        elif r.command == Command.RELAX:
            self.sim.relax()
        elif r.command == Command.STOP:
            self.finished = True
            self._pending = None
            return pend, None
        if not r.holding:
            self.sim.set_resistance(r.lin)
        self._snap = self.sim.snapshot()
        rows, phases, recruit = self.sim.advance(r.steps)
        self.block_index = r.block_index
        self._pending = FinalSamples(self.sim.n - r.steps + 1, rows, phases, self.trial_index,
                                     recruit)
        return pend, self._bar_block(self._pending)

    def _bar_block(self, s: FinalSamples) -> BarBlock:
        cols = s.rows[:, _BAR_CHANNELS].T.copy()     # one copy; each row contiguous
        return BarBlock(self.block_index, s.first_sample, s.trial_index, cols[0], cols[1],
                        cols[2], cols[3], cols[4], s.phase.copy())


class DeviceEndpoint:
    """
    The device's side: solenoid, sensors, trigger, trial sequence, linearization.

    ``arm``/``release``/``start_trial`` may be called from any thread (the services); they
    answer at once from the solenoid's state and take effect at the next block boundary.
    """

    def __init__(self, config: RigConfig, params=None):
        self.config = config
        self.p = _params(params)
        self.dp = DeviceParams.from_vector(self.p)
        self.solenoid = SolenoidMachine()
        seeds = np.random.SeedSequence([config.seed, 0xdef1ce]).spawn(2)
        self.gauge = StrainGauge(config.sensors, np.random.default_rng(seeds[0]))
        self.position = PositionSensor(config.sensors, np.random.default_rng(seeds[1]))
        self.decimation = config.decimation
        self.lock = threading.RLock()
        self.counter = 0
        self.trial_index = 0
        self.trials_done = 0
        self.finished = False
        self.condition = config.condition()
        self._pending: list = []           # (kind, arg) from the services
        self._next_threshold_n = None      # armed while IDLE: for the next trial
        self._start_requested: model.Condition | None = None
        self._trial = TrialState.BETWEEN
        self._resistance: ResistanceModel | None = None
        self._n_release = -1
        self._t_release = math.nan
        self._impact_t_rel = math.nan
        self._peak_n = -math.inf
        self._last: LastSample | None = None

    # --- commands from the services (any thread) -------------------------------------------
    def reachable_threshold_n(self, cond: model.Condition) -> float:
        """
        Return the highest measured force [N] the subject reaches under ``cond``.

        The subject ramps to Fstart and holds it; tremor (3 x its RMS) and, with the sensor
        models on, the gauge's gain, offset and 3 standard deviations of its noise lift the
        measured peak.  A threshold above it would never release the bar.
        """
        f = cond.fstart_n + 3.0 * self.config.tremor_n
        s = self.config.sensors
        if s.enabled:
            f = s.gauge_gain * f + s.gauge_offset_n + 3.0 * s.gauge_noise_n
        return f

    def _check_reachable(self, threshold_n: float, cond: model.Condition, trial: int) -> None:
        top = self.reachable_threshold_n(cond)
        if math.isfinite(threshold_n) and threshold_n > top:
            raise ThresholdOutOfRange(
                f'threshold {threshold_n:g} N cannot be reached: in trial {trial} '
                f'({cond.label}) the subject bites {cond.fstart_n:g} N and the gauge reads at '
                f'most about {top:.1f} N; reachable thresholds: 0-{top:.1f} N')

    def arm(self, threshold_n: float) -> str:
        threshold_n = float(threshold_n)
        with self.lock:
            if self.solenoid.state == Solenoid.IDLE:
                # between trials the experimenter may arm for the next one, as before a bite
                if self.finished or self.trials_done >= self.config.trials:
                    raise CommandRejected(f'all {self.config.trials} trials are done '
                                          '(state IDLE); nothing to arm for')
                if not (self.config.autostart or self._start_requested is not None):
                    raise CommandRejected('no trial is running or about to start (state '
                                          'IDLE); start one with /rig/start_trial first')
                SolenoidMachine(Solenoid.HOLDING).arm(threshold_n)   # the same checks
                self._check_reachable(threshold_n, self._start_requested
                                      or self.config.condition(), self.trial_index + 1)
                self._next_threshold_n = threshold_n
                self._pending.append(('arm', threshold_n))
                return (f'armed for trial {self.trial_index + 1}: releases at the first force '
                        f'sample >= {threshold_n:g} N')
            if math.isfinite(threshold_n) and threshold_n > 0.0:
                self._check_reachable(threshold_n, self.condition, self.trial_index)
            msg = self.solenoid.arm(threshold_n)
            self._pending.append(('arm', threshold_n))
            return msg

    def release(self) -> str:
        with self.lock:
            msg = self.solenoid.check_release()
            if self._trial is TrialState.STARTING:
                raise CommandRejected(f'trial {self.trial_index} is only starting; release '
                                      'once its loading has begun')
            self.solenoid.state = Solenoid.RELEASED
            self._pending.append(('release', None))
            return msg

    def start_trial(self, condition: model.Condition | None = None) -> str:
        with self.lock:
            if self.config.autostart:
                raise CommandRejected('the rig starts its trials by itself (autostart:=true)')
            if self.finished or self.trials_done >= self.config.trials:
                raise CommandRejected(f'all {self.config.trials} trials are done')
            running = self._trial is TrialState.RUNNING
            if running or self._start_requested is not None:
                raise CommandRejected(f'trial {self.trial_index + (not running)} is '
                                      f'{"running" if running else "about to start"}; '
                                      'wait for TRIAL_DONE')
            cond = condition or self.config.condition()
            try:
                cfg = self.config.with_condition(cond)
            except ConfigError as error:
                raise CommandRejected(str(error).rstrip('.')) from None
            self._start_requested = cfg.condition()
            return f'trial {self.trial_index + 1} starts: {cfg.condition().label}'

    # --- one block ---------------------------------------------------------------------------
    def on_bar_state(self, b: BarBlock) -> tuple[ResistanceReply, DeviceOutput]:
        with self.lock:
            return self._on_bar_state(b)

    def _on_bar_state(self, b: BarBlock) -> tuple[ResistanceReply, DeviceOutput]:
        out = DeviceOutput(b.steps)
        boundary = max(b.first_sample - 1, 0)   # block 0 is sample 0 alone
        command, at = Command.NONE, -1
        if self._trial is TrialState.STARTING:   # its first block: the loading's samples
            self._trial = TrialState.RUNNING
        for kind, arg in self._pending:
            if kind == 'arm':
                self._event(out, EventKind.ARMED, boundary, arg,
                            f'threshold {arg:g} N (service)', True)
            elif kind == 'release' and command == Command.NONE:
                command, at = Command.RELEASE, boundary
                self._released(out, boundary, 'manual release (service)', True)
        self._pending.clear()
        if (command == Command.NONE and self._start_requested is not None
                and self._trial is not TrialState.RUNNING and self._last is not None
                and self._last.phase == Phase.REST):
            # a requested start takes effect at the boundary, like the other commands
            cond, self._start_requested = self._start_requested, None
            command, at = self._start(out, boundary, cond, by_service=True)
        if command == Command.NONE:
            command, at = (self._process_held(b, out) if self._resistance is None
                           else self._process(b, out))
        reply = self._reply(b, command, at)
        return reply, out.finish()

    def _process_held(self, b: BarBlock, out: DeviceOutput):
        """
        ``_process`` while the solenoid holds the bar: the sensors in one compiled call.

        The same samples, draws and decisions as the per-sample loop (which runs after the
        release): it stops at the sample where the threshold triggers or a trial starts,
        and the device acts there as the loop would.
        """
        cfg = self.config
        running = self._trial is TrialState.RUNNING
        if running:
            stop = SENSE_TO_TRIGGER if self.solenoid.state == Solenoid.ARMED else SENSE_TO_END
        else:
            starts = (not self.finished
                      and ((cfg.autostart and self.trials_done < cfg.trials)
                           or self._start_requested is not None))
            stop = SENSE_TO_REST if starts else SENSE_TO_END
        gauge, position, sc = self.gauge, self.position, cfg.sensors
        if sc.enabled:
            gauge.noise.ensure(b.steps)
            position.noise.ensure(b.steps)
        last = self._last
        taken, stopped, m, state, ig, ip, measured = sense_block(
            b.first_sample, self.decimation, b.f_n, b.x_m, b.phase, _HELD_PHASE_CODES,
            int(Phase.REST), stop, self.solenoid.threshold_n, sc.enabled, gauge.alpha,
            gauge.state is not None, 0.0 if gauge.state is None else gauge.state,
            sc.gauge_gain, sc.gauge_offset_n, sc.gauge_noise_n, gauge.noise.buffer,
            gauge.noise.at, sc.position_noise_m, sc.position_resolution_m,
            position.noise.buffer, position.noise.at, last is not None,
            0.0 if last is None else last.measured_n, self.dp.offset_n, out.sample,
            out.force_n, out.bridge_mv_v, out.position_m, out.resistance)
        gauge.state, gauge.noise.at, position.noise.at = state, ig, ip
        out.counter[:m] = np.arange(self.counter, self.counter + m)
        out.holding[:m] = True
        out.size = m
        self.counter += m
        i = taken - 1
        n = b.first_sample + i
        self._last = LastSample(n, float(b.x_m[i]), float(b.v_m_s[i]), float(b.f_n[i]),
                                measured, float(b.xm_m[i]), float(b.vm_m_s[i]),
                                Phase(int(b.phase[i])))
        if not stopped:
            return Command.NONE, -1
        if running:
            self.solenoid.state = Solenoid.RELEASED
            self._released(out, n, f'threshold {self.solenoid.threshold_n:g} N reached', False)
            return Command.RELEASE, n
        if cfg.autostart and self.trials_done < cfg.trials:
            return self._start(out, n, self.config.condition())
        cond, self._start_requested = self._start_requested, None
        return self._start(out, n, cond, by_service=True)

    def _process(self, b: BarBlock, out: DeviceOutput):
        """Take a block's samples one by one (after the release)."""
        cfg = self.config
        travel = self.condition.travel_m
        free_jaw = self.condition.free_jaw
        for i in range(b.steps):
            n = b.first_sample + i
            phase = _PHASE_OF[b.phase[i]]
            if phase is None:
                phase = Phase(int(b.phase[i]))      # not a phase: its ValueError
            x, v, f = float(b.x_m[i]), float(b.v_m_s[i]), float(b.f_n[i])
            xm, vm = float(b.xm_m[i]), float(b.vm_m_s[i])
            self.gauge.step(f)
            sampled = n % self.decimation == 0
            measured = self._last.measured_n if self._last is not None else f
            if sampled:
                measured, bridge = self.gauge.read()
                released = self._resistance is not None
                if released and not free_jaw:
                    res = self._resistance.components(n * DT_S - self._t_release, x, v)
                else:
                    # held (or free jaw): the solenoid takes whatever the bite gives
                    f_res = 0.0 if released else f
                    res = (f_res, 0.0 if released else self.dp.offset_n,
                           0.0 if released else f_res - self.dp.offset_n, 0.0, 0.0)
                out.add(n, self.counter, measured, bridge, self.position.read(x),
                        not released, res)
                self.counter += 1
            prev = self._last
            self._last = LastSample(n, x, v, f, measured, xm, vm, phase)
            if self._resistance is not None:
                if sampled:
                    self._peak_n = max(self._peak_n, measured)
                done = self._after_release(out, n, prev, travel, free_jaw)
                if done:
                    return (Command.STOP if self.finished else Command.RELAX), n
                continue
            if (self._trial is TrialState.RUNNING and phase in _HELD_PHASES and sampled
                    and self.solenoid.triggers(measured)):
                self.solenoid.state = Solenoid.RELEASED
                self._released(out, n, f'threshold {self.solenoid.threshold_n:g} N reached',
                               False)
                return Command.RELEASE, n
            if (self._trial is not TrialState.RUNNING and phase == Phase.REST
                    and not self.finished):
                if cfg.autostart and self.trials_done < cfg.trials:
                    return self._start(out, n, self.config.condition())
                if self._start_requested is not None:
                    cond, self._start_requested = self._start_requested, None
                    return self._start(out, n, cond, by_service=True)
        return Command.NONE, -1

    def _start(self, out, n, cond, by_service=False):
        self.trial_index += 1
        self.condition = cond
        self._trial = TrialState.STARTING    # RUNNING with the trial's first block
        self.solenoid.state = Solenoid.HOLDING
        self.solenoid.threshold_n = math.nan
        self._resistance = None
        self._impact_t_rel = math.nan
        self._peak_n = -math.inf
        self._event(out, EventKind.LOADING, n + 1, self._last.measured_n,
                    f'trial {self.trial_index}: {cond.label}', by_service)
        if self._next_threshold_n is not None:      # armed by the service before the start
            self.solenoid.state = Solenoid.ARMED
            self.solenoid.threshold_n, self._next_threshold_n = self._next_threshold_n, None
        elif self.config.auto_trigger:
            self.solenoid.state = Solenoid.ARMED
            self.solenoid.threshold_n = cond.fstart_n
            self._event(out, EventKind.ARMED, n, cond.fstart_n,
                        f'threshold {cond.fstart_n:g} N (auto_trigger)', False)
        return Command.START_TRIAL, n

    def _released(self, out, n, why, by_service):
        last = self._last
        f_true = last.f_n
        self._n_release = n
        self._t_release = n * DT_S
        self._resistance = ResistanceModel(self.dp, f_true, self.condition.travel_m)
        self._event(out, EventKind.RELEASED, n, last.measured_n,
                    f'{why}; true bite force {f_true:.6g} N', by_service)

    def _after_release(self, out, n, prev, travel, free_jaw) -> bool:
        t_rel = n * DT_S - self._t_release
        last = self._last
        pos, vel = (last.xm_m, last.vm_m_s) if free_jaw else (last.x_m, last.v_m_s)
        if math.isnan(self._impact_t_rel) and pos >= travel and prev is not None:
            p_pos, p_vel = (prev.xm_m, prev.vm_m_s) if free_jaw else (prev.x_m, prev.v_m_s)
            s = hermite_crossing(p_pos, pos, p_vel, vel, DT_S, travel)
            self._impact_t_rel = t_rel - DT_S + s * DT_S
            v_imp = p_vel + s * (vel - p_vel)
            self.solenoid.state = Solenoid.ON_END_STOP
            self._event(out, EventKind.IMPACT, n, v_imp,
                        f'{"mandible" if free_jaw else "lower bar"} reached the travel distance '
                        f'{travel * 1e3:g} mm at {self._impact_t_rel * 1e3:.4f} ms after release',
                        False)
        after = 0.0 if free_jaw else self.config.after_impact_s
        end = (not math.isnan(self._impact_t_rel)
               and t_rel >= self._impact_t_rel + after - 1e-12)
        if end or t_rel >= self.config.max_release_s - 1e-12:
            self.trials_done += 1
            self.finished = self.trials_done >= self.config.trials
            self.solenoid.state = Solenoid.IDLE
            self._trial = TrialState.BETWEEN
            self._resistance = None
            self._event(out, EventKind.TRIAL_DONE, n, self._peak_n,
                        f'trial {self.trial_index} done' + ('' if end else ' without impact'),
                        False)
            return True
        return False

    def _event(self, out, kind, sample, value, detail, by_service):
        out.events.append(Event(kind, self.trial_index, int(sample), float(value), detail,
                                by_service))

    def _reply(self, b: BarBlock, command: Command, at: int) -> ResistanceReply:
        cfg = self.config
        released = self._resistance is not None and not self.condition.free_jaw
        steps = cfg.released_block_steps if self._resistance is not None else cfg.block_steps
        lin = Linearization()
        if released:
            last = self._last
            lin = self._resistance.linearize(last.n * DT_S - self._t_release, last.x_m,
                                             last.v_m_s, steps * DT_S)
        return ResistanceReply(
            block_index=b.block_index + 1, steps=steps, holding=not released, lin=lin,
            rollback_sample=at, command=command, trial_index=self.trial_index,
            condition=self.condition if command == Command.START_TRIAL else None)


# --- offline driver ------------------------------------------------------------------------
@dataclasses.dataclass
class OfflineRun:
    """Everything the rig would publish, as arrays (SI; times are sample * 0.1 ms)."""

    sample: np.ndarray          # sensor samples' global indices
    counter: np.ndarray
    force_n: np.ndarray         # strain gauge (calibrated)
    bridge_mv_v: np.ndarray
    position_m: np.ndarray      # position sensor
    resistance: np.ndarray      # n x 5 DeviceResistance components
    holding: np.ndarray
    jaw_sample: np.ndarray      # every final simulator sample
    jaw: np.ndarray             # rows of layout.CHANNELS
    jaw_phase: np.ndarray
    jaw_trial: np.ndarray
    events: list
    blocks: int
    block_samples: np.ndarray | None = None   # sensor samples per block (SensorBlock sizes)

    @property
    def t_s(self) -> np.ndarray:
        return self.sample * DT_S

    def events_of(self, kind: EventKind) -> list:
        return [e for e in self.events if e.kind == kind]


def commands_from_events(events) -> list:
    """Return the service commands behind a recorded run, as ``run_offline`` takes them."""
    cmds = []
    for e in events:
        if not e.by_service:
            continue
        kind = EventKind(e.kind)
        if kind == EventKind.ARMED:
            cmds.append((e.sample, 'arm', e.value))
        elif kind == EventKind.RELEASED:
            cmds.append((e.sample, 'release', None))
        elif kind == EventKind.LOADING:
            cmds.append((e.sample - 1, 'start', None))
    return cmds


def run_offline(config: RigConfig, commands=(), params=None, max_blocks=10_000_000,
                conditions=None) -> OfflineRun:
    """
    Drive simulator and device in-process through exactly the rig's block sequence.

    ``commands``: (boundary_sample, kind, arg) with kind 'arm' (arg threshold N), 'release'
    or 'start' (arg a model.Condition or None); each is given to the device just before the
    block that starts after ``boundary_sample``, as a service call would be.
    """
    sim = SimulatorEndpoint(config, params)
    dev = DeviceEndpoint(config, params)
    cmds = sorted(commands, key=lambda c: c[0])
    outs, events = [], []
    jaw_s, jaw, jaw_ph, jaw_tr = [], [], [], []
    bar = sim.first_block()
    blocks = 0
    while bar is not None and blocks < max_blocks:
        while cmds and cmds[0][0] <= bar.first_sample - 1:
            _, kind, arg = cmds.pop(0)
            if kind == 'arm':
                dev.arm(arg)
            elif kind == 'release':
                dev.release()
            elif kind == 'start':
                dev.start_trial(arg)
        reply, out = dev.on_bar_state(bar)
        outs.append(out)
        events.extend(out.events)
        final, bar = sim.on_resistance(reply)
        n = len(final.rows)
        jaw_s.append(np.arange(final.first_sample, final.first_sample + n))
        jaw.append(final.rows)
        jaw_ph.append(final.phase)
        jaw_tr.append(np.full(n, final.trial_index))
        blocks += 1

    def joined(name):
        return np.concatenate([getattr(o, name) for o in outs])
    return OfflineRun(
        joined('sample'), joined('counter'), joined('force_n'), joined('bridge_mv_v'),
        joined('position_m'), joined('resistance').reshape(-1, 5), joined('holding'),
        np.concatenate(jaw_s), np.concatenate(jaw), np.concatenate(jaw_ph),
        np.concatenate(jaw_tr), events, blocks, np.array([o.size for o in outs], np.int64))


def warm_up(params=None) -> float:
    """
    Run one short trial offline, so that every compiled (numba) function is loaded.

    numba loads its cached machine code at a function's first call: in a fresh process
    that cost ~0.1 s inside the first trial, which stalls a real-time rig at its start and
    halves the measured speed of a short one.  Returns the wall seconds it took.
    """
    t0 = time.perf_counter()
    cfg = RigConfig(auto_trigger=True, realtime=False, ramp_rate_n_s=10000.0,
                    after_impact_s=0.001)
    run_offline(cfg, params=params)
    return time.perf_counter() - t0
