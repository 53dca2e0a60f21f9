"""
ROS 2 node of the unloading device: a thin adapter over rig.lockstep.DeviceEndpoint.

Takes the simulator's BarStateBlock, publishes every sensor sample of the block in one
/rig/sensor_block (SensorBlock, sample_rate_hz) and, at display_rate_hz, on the per-sample
topics (/sensors/strain_gauge, /sensors/lower_bar_position, /device/resistance), then
/rig/events and /rig/trial_condition, and answers with the next ResistanceBlock.  Its
services change the solenoid's state at once and take effect at the next block boundary; a
call the state does not allow is answered accepted=false with the reason, never with an
exception.

Isolation: the device answers only blocks of its run (``run_id``; a standalone device
adopts the run of the first block 0 it sees); blocks of another run are dropped and
counted (``runs``, a ``messages.RunFilter``).  A release carries the wall-clock time the
experimenter asked for it; one asked before the current trial began was meant for an
earlier trial and is refused.
"""

from __future__ import annotations

import collections
import sys
import time

from rclpy.node import Node

from jaw_interfaces.msg import BarStateBlock
from jaw_interfaces.srv import ArmSolenoid, ReleaseSolenoid, StartTrial

from ..recording import format as fmt
from ..recording import messages as msgs
from ..rig import config as rc
from ..rig.device_model import CommandRejected, ThresholdOutOfRange
from ..rig.lockstep import Command, DeviceEndpoint, EventKind
from . import messages as mm
from .publishing import RigPublisher


class DeviceNode(Node):
    """The solenoid, the device's Fresistance and the rig's sensors."""

    def __init__(self, config: rc.RigConfig | None = None, params=None,
                 name: str = 'unloading_device', sink=None, run_id: int | None = None,
                 direct: bool = False, **kwargs):
        super().__init__(name, **kwargs)
        self.config = config if config is not None else mm.config_from_node(self, params)
        self.endpoint = DeviceEndpoint(self.config, params)
        # run_id None: adopt the run of the first block 0
        self.runs = mm.RunFilter(self.get_logger(), 'lockstep blocks', run_id)
        self.pub_block = RigPublisher(self, fmt.SENSOR_BLOCK, sink)
        self.pub_gauge = RigPublisher(self, fmt.STRAIN_GAUGE, sink)
        self.pub_position = RigPublisher(self, fmt.POSITION, sink)
        self.pub_resistance = RigPublisher(self, fmt.RESISTANCE, sink)
        self.pub_events = RigPublisher(self, fmt.EVENTS, sink)
        self.pub_condition = RigPublisher(self, fmt.TRIAL_CONDITION, sink)
        self.pub_reply = RigPublisher(self, fmt.RESISTANCE_BLOCK, sink)
        self._pubs = (self.pub_block, self.pub_gauge, self.pub_position, self.pub_resistance,
                      self.pub_events,
                      self.pub_condition, self.pub_reply)
        self.direct = direct
        self.outbox = collections.deque()     # direct: replies for the simulator in-process
        if not direct:
            self.create_subscription(BarStateBlock, fmt.BAR_STATE_BLOCK.ros_name,
                                     self._on_block, mm.RELIABLE_ALL)
        self.create_service(ArmSolenoid, fmt.SERVICE_ARM, self._arm)
        self.create_service(ReleaseSolenoid, fmt.SERVICE_RELEASE, self._release)
        self.create_service(StartTrial, fmt.SERVICE_START_TRIAL, self._start_trial)
        self.finished = False
        self._trial_began_unix_ns = 0     # wall clock of the current trial's LOADING

    @property
    def published(self) -> dict:
        """Messages published per topic."""
        return {p.topic: p.count for p in self._pubs}

    # --- lockstep ------------------------------------------------------------------------------
    def _on_block(self, msg: BarStateBlock) -> None:
        """Take one simulator block from DDS (a standalone device)."""
        if self.runs.accepts(msg.run_id, adopt=msg.block_index == 0):
            self.take_block(msgs.bar_block_from_msg(msg))

    def take_block(self, block) -> None:
        """Take one ``BarBlock`` of this run (``direct``: handed over in-process) and answer."""
        reply, out = self.endpoint.on_bar_state(block)
        self._publish_samples(out)
        for event in out.events:
            self.pub_events.publish(msgs.event_to_msg(event))
            if event.kind == EventKind.LOADING:
                self._trial_began_unix_ns = time.time_ns()
                self.pub_condition.publish(msgs.condition_to_msg(self.endpoint.condition,
                                                                 self.endpoint.p))
            self.get_logger().info(f'{EventKind(event.kind).name} trial {event.trial_index} '
                                   f'sample {event.sample}: {event.detail}')
        if reply.rollback_sample >= 0:
            first = reply.rollback_sample + 1
        else:
            first = block.first_sample + block.steps
        self.pub_reply.publish_values(msgs.reply_values(reply, first, self.runs.run_id))
        if self.direct:
            self.outbox.append(reply)
        if reply.command == Command.STOP:
            self.finished = True

    def _publish_samples(self, out) -> None:
        # by value (CDR packed from the numbers): building three messages with headers
        # 10 000 times a second was the device's largest cost
        if not out.size:
            return
        ns = out.sample
        first = int(ns[0])
        self.pub_block.publish_values(msgs.sensor_block_values(
            ns, out.counter, out.force_n, out.bridge_mv_v, out.position_m, out.holding,
            out.resistance, self.config.decimation), first * msgs.NS_PER_SAMPLE)
        every = self.config.display_every
        counter0 = int(out.counter[0])
        # the samples of the display rate: counters that are multiples of ``every``
        for j in range(-counter0 % every, out.size, every):
            n, counter = int(ns[j]), counter0 + j
            t = n * msgs.NS_PER_SAMPLE
            self.pub_gauge.publish_values(
                msgs.gauge_values(n, counter, float(out.force_n[j]), float(out.bridge_mv_v[j])),
                t)
            self.pub_position.publish_values(
                msgs.position_values(n, counter, float(out.position_m[j])), t)
            self.pub_resistance.publish_values(
                msgs.resistance_values(n, counter, bool(out.holding[j]), out.resistance[j]), t)

    # --- services --------------------------------------------------------------------------------
    def _answer(self, response, action):
        try:
            response.message = action()
            response.accepted = True
        except CommandRejected as why:
            response.accepted = False
            response.message = str(why)
            if isinstance(why, ThresholdOutOfRange):
                response.out_of_range = True
        self.get_logger().info(f'{"accepted" if response.accepted else "rejected"}: '
                               f'{response.message}')
        return response

    def _arm(self, request, response):
        return self._answer(response, lambda: self.endpoint.arm(request.threshold_n))

    def _release(self, request, response):
        def release():
            asked = request.requested_unix_ns
            began = self._trial_began_unix_ns
            if asked and began and asked < began:
                late = (began - asked) * 1e-9
                raise CommandRejected(
                    f'this release was asked {late:.1f} s before trial '
                    f'{self.endpoint.trial_index} began, so it was meant for an earlier trial; '
                    'not applied (release again to release this one)')
            return self.endpoint.release()
        return self._answer(response, release)

    def _start_trial(self, request, response):
        def start():
            cond = msgs.condition_from_msg(request.condition, self.config.condition())
            return self.endpoint.start_trial(cond)
        return self._answer(response, start)


def main(args=None, stop=None):
    """Run the unloading device alone (the simulator runs elsewhere)."""
    return mm.spin_until_finished(DeviceNode, 'unloading_device', args, stop)


if __name__ == '__main__':
    from jaw_sim_pkg.nodes.entry import run_main
    sys.exit(run_main(main))
