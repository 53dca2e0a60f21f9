"""
ROS 2 node of the jaw simulator: a thin adapter over rig.lockstep.SimulatorEndpoint.

Publishes /clock (simulated time), /jaw/state and the lockstep's BarStateBlock; takes the
device's ResistanceBlock.  Simulated time only moves when the device answers a block, so no
wall-clock race can change a result.  Pacing only decides *when* a block goes out:
``realtime`` keeps simulated time behind the wall clock; without it the rig runs as fast as
it can, except while it waits for the experimenter (subject holding or at rest), where it
paces too, so that a human's trigger meets a bag of sensible size.

``direct`` (the composed rig): the device is in this process, and the lockstep records go
to it through ``outbox`` (``RigNodes`` hands them over, ``take_reply`` takes the answer)
instead of a DDS round trip per block, which was the rig's largest cost; they are still
published (and recorded) for observers.  Every high-rate message is published by value
(``RigPublisher.publish_values``): CDR bytes packed from the numbers, no message object.
Every lockstep message carries the rig's random ``run_id``; a reply of another run (a
second rig on the same topics) is dropped and counted (``runs``, a ``messages.RunFilter``),
never applied.
"""

from __future__ import annotations

import collections
import random
import sys
import time

from rclpy.node import Node
from rclpy.task import Future
from std_msgs.msg import Float64

from jaw_interfaces.msg import ResistanceBlock

from ..recording import format as fmt
from ..recording import messages as msgs
from ..rig import config as rc
from ..rig.lockstep import SimulatorEndpoint
from ..rig.subject import Phase
from . import messages as mm
from .publishing import RigPublisher

_WAITING_PHASES = (Phase.HOLDING, Phase.REST)


class RealtimeMonitor:
    """
    With ``realtime``: the lag of simulated time behind the wall clock, published each second.

    A rig that cannot keep pace says so at once, with the factor it runs at (simulated s
    per wall s over the last second), and again every ``REPEAT_S`` while it stays behind.
    """

    WINDOW_S = 1.0
    BEHIND_S = 0.05       # lag that counts as not keeping up
    REPEAT_S = 10.0

    def __init__(self, publisher, logger):
        self._pub, self._log = publisher, logger
        self._window = None          # (wall s, simulated s) at the window's start
        self._told = -float('inf')
        self.lag_s = 0.0
        self.factor = float('nan')

    def update(self, wall_s: float, sim_s: float) -> None:
        """Take the pacing's elapsed wall and simulated time [s] since its anchor."""
        self.lag_s = max(0.0, wall_s - sim_s)
        if self._window is None:
            self._window = (wall_s, sim_s)
            return
        w0, s0 = self._window
        if wall_s - w0 < self.WINDOW_S:
            return
        self.factor = (sim_s - s0) / (wall_s - w0)
        self._window = (wall_s, sim_s)
        self._pub.publish(Float64(data=self.lag_s))
        behind = self.lag_s > self.BEHIND_S and self.factor < 1.0
        if behind and wall_s - self._told > self.REPEAT_S:
            self._told = wall_s
            self._log.warn(f'realtime: cannot keep up with the wall clock: running at '
                           f'{self.factor:.2f}x (simulated {sim_s - s0:.2f} s in the last '
                           f'{wall_s - w0:.2f} s), {self.lag_s:.2f} s behind')


class SimulatorNode(Node):
    """The jaw, the subject in it, and the simulated clock."""

    def __init__(self, config: rc.RigConfig | None = None, params=None, ready=None,
                 name: str = 'jaw_simulator', sink=None, run_id: int | None = None,
                 direct: bool = False, **kwargs):
        super().__init__(name, **kwargs)
        self.config = config if config is not None else mm.config_from_node(self, params)
        self.endpoint = SimulatorEndpoint(self.config, params)
        self.runs = mm.RunFilter(self.get_logger(), 'lockstep replies',
                                 run_id if run_id else random.getrandbits(63) | 1)
        self._ready = ready          # extra start condition
        self.pub_clock = RigPublisher(self, fmt.CLOCK, sink)
        self.pub_state = RigPublisher(self, fmt.JAW_STATE, sink)
        self.pub_block = RigPublisher(self, fmt.BAR_STATE_BLOCK, sink)
        self.direct = direct
        self.outbox = collections.deque()     # direct: blocks for the device in-process
        if not direct:
            self.create_subscription(ResistanceBlock, fmt.RESISTANCE_BLOCK.ros_name,
                                     self._on_reply, mm.RELIABLE_ALL)
        self.started = False
        self.finished = False
        self.done = Future()          # set after the last trial
        self._next_block = None
        self._pace_timer = None
        self._anchor = None          # (wall s, simulated s) of the pacing
        self._realtime = RealtimeMonitor(self.create_publisher(Float64, 'rig/realtime_lag',
                                                               mm.RELIABLE_ALL),
                                         self.get_logger())
        self._start_timer = self.create_timer(0.02, self._try_start)

    # --- start: once the device listens and answers (and the recorder, if any, listens) -----
    def _try_start(self) -> None:
        if self.started:
            return
        if not self.direct and self.pub_block.get_subscription_count() < 1:
            return
        if not self.direct and self.count_publishers(fmt.RESISTANCE_BLOCK.ros_name) < 1:
            return
        if self._ready is not None and not self._ready():
            return
        self.started = True
        self._start_timer.cancel()
        self.destroy_timer(self._start_timer)
        self._anchor = (time.monotonic(), 0.0) if self.config.realtime else None
        self.get_logger().info(f'starting: {self.config.condition().label}, '
                               f'realtime={self.config.realtime}')
        self._send(self.endpoint.first_block())

    # --- one exchange --------------------------------------------------------------------------
    @property
    def published(self) -> dict:
        """Messages published per topic."""
        return {p.topic: p.count for p in (self.pub_clock, self.pub_state, self.pub_block)}

    def _on_reply(self, msg: ResistanceBlock) -> None:
        """Take the device's reply from DDS (a standalone simulator)."""
        if self.runs.accepts(msg.run_id):
            self.take_reply(msgs.reply_from_msg(msg))

    def take_reply(self, reply) -> None:
        """Take the device's ``ResistanceReply`` of this run (``direct``: handed over)."""
        if self.finished or not self.started:
            return
        final, block = self.endpoint.on_resistance(reply)
        self._publish_final(final)
        if block is None:
            self.finished = True
            self.get_logger().info('last trial done')
            self.done.set_result(True)
            return
        delay = self._pace(block)
        if delay > 0.0:
            self._next_block = block
            self._pace_timer = self.create_timer(delay, self._send_paced)
        else:
            self._send(block)

    def _send_paced(self) -> None:
        # a periodic timer may fire again before the executor has dropped it: once per block
        if self._pace_timer is not None:
            self._pace_timer.cancel()
            self.destroy_timer(self._pace_timer)
            self._pace_timer = None
        block, self._next_block = self._next_block, None
        if block is not None:
            self._send(block)

    def _send(self, block) -> None:
        self.pub_block.publish_values(msgs.bar_block_values(block, self.runs.run_id))
        if self.direct:
            self.outbox.append(block)

    def _pace(self, block) -> float:
        """Seconds to wait before ``block`` goes out (0 when simulated time is behind)."""
        t_end = (block.first_sample + block.steps - 1) * rc.DT_S
        waiting = Phase(int(block.phase[-1])) in _WAITING_PHASES
        if not self.config.realtime:
            if not waiting:
                self._anchor = None
                return 0.0
            if self._anchor is None:
                # the wait's first block goes out at once, the pace holds from its end: the
                # auto-trigger releases in it (ramp at Fstart), and a paced first block cost a
                # timer's wake-up (1-8 ms) in every trial
                self._anchor = (time.monotonic(), t_end)
                return 0.0
        wall0, sim0 = self._anchor
        now = time.monotonic()
        if self.config.realtime:
            self._realtime.update(now - wall0, t_end - sim0)
        return max(0.0, (t_end - sim0) - (now - wall0))

    def _publish_final(self, final) -> None:
        dec = self.config.state_decimation
        first = final.first_sample
        for i in range(len(final.rows)):
            n = first + i
            if n % dec == 0:
                # the running counter of /jaw/state is its publisher's count
                self.pub_state.publish_values(
                    msgs.jaw_state_values(n, self.pub_state.count, final.rows[i],
                                          final.recruitment[i]), n * msgs.NS_PER_SAMPLE)
        if len(final.rows):
            last = first + len(final.rows) - 1
            self.pub_clock.publish_values(msgs.stamp_values(last), last * msgs.NS_PER_SAMPLE)


def main(args=None, stop=None):
    """Run the jaw simulator alone (the device and a recorder run elsewhere)."""
    return mm.spin_until_finished(SimulatorNode, 'jaw_simulator', args, stop)


if __name__ == '__main__':
    from jaw_sim_pkg.nodes.entry import run_main
    sys.exit(run_main(main))
