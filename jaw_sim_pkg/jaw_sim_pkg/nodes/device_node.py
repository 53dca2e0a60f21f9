"""
ROS 2 node of the unloading device: a thin adapter over rig.lockstep.DeviceEndpoint.

Takes the simulator's BarStateBlock, publishes the sensors at sample_rate_hz
(/sensors/strain_gauge, /sensors/lower_bar_position), /device/resistance, /rig/events and
/rig/trial_condition, and answers with the next ResistanceBlock.  Its services change the
solenoid's state at once and take effect at the next block boundary; a call the state does
not allow is answered accepted=false with the reason, never with an exception.
"""

from __future__ import annotations

import sys

from rclpy.node import Node

from jaw_interfaces.msg import (BarStateBlock, DeviceResistance, LowerBarPosition,
                                ResistanceBlock, StrainGaugeForce, TrialCondition, TrialEvent)
from jaw_interfaces.srv import ArmSolenoid, ReleaseSolenoid, StartTrial

from ..rig import config as rc
from ..rig.device_model import CommandRejected
from ..rig.lockstep import Command, DeviceEndpoint, EventKind
from . import messages as mm


class DeviceNode(Node):
    """The solenoid, the device's Fresistance and the rig's sensors."""

    def __init__(self, config: rc.RigConfig | None = None, params=None,
                 name: str = 'unloading_device', **kwargs):
        super().__init__(name, **kwargs)
        self.config = config if config is not None else mm.config_from_node(self, params)
        self.endpoint = DeviceEndpoint(self.config, params)
        q = mm.RELIABLE_ALL
        self.pub_gauge = self.create_publisher(StrainGaugeForce, rc.TOPIC_STRAIN_GAUGE, q)
        self.pub_position = self.create_publisher(LowerBarPosition, rc.TOPIC_POSITION, q)
        self.pub_resistance = self.create_publisher(DeviceResistance, rc.TOPIC_RESISTANCE, q)
        self.pub_events = self.create_publisher(TrialEvent, rc.TOPIC_EVENTS, q)
        self.pub_condition = self.create_publisher(TrialCondition, rc.TOPIC_TRIAL_CONDITION,
                                                   mm.LATCHED)
        self.pub_reply = self.create_publisher(ResistanceBlock, rc.TOPIC_RESISTANCE_BLOCK, q)
        self.create_subscription(BarStateBlock, rc.TOPIC_BAR_STATE_BLOCK, self._on_block, q)
        self.create_service(ArmSolenoid, rc.SERVICE_ARM, self._arm)
        self.create_service(ReleaseSolenoid, rc.SERVICE_RELEASE, self._release)
        self.create_service(StartTrial, rc.SERVICE_START_TRIAL, self._start_trial)
        self.published = dict.fromkeys((rc.TOPIC_STRAIN_GAUGE, rc.TOPIC_POSITION,
                                        rc.TOPIC_RESISTANCE, rc.TOPIC_EVENTS,
                                        rc.TOPIC_TRIAL_CONDITION, rc.TOPIC_RESISTANCE_BLOCK), 0)
        self.finished = False
        self._msg_gauge = StrainGaugeForce()
        self._msg_gauge.header.frame_id = 'strain_gauge'
        self._msg_position = LowerBarPosition()
        self._msg_position.header.frame_id = 'lower_bar_position_sensor'
        self._msg_resistance = DeviceResistance()
        self._msg_resistance.header.frame_id = 'unloading_device'

    # --- lockstep ------------------------------------------------------------------------------
    def _on_block(self, msg: BarStateBlock) -> None:
        block = mm.bar_block_from_msg(msg)
        reply, out = self.endpoint.on_bar_state(block)
        self._publish_samples(out)
        for event in out.events:
            self.pub_events.publish(mm.event_to_msg(event))
            self.published[rc.TOPIC_EVENTS] += 1
            if event.kind == EventKind.LOADING:
                self.pub_condition.publish(mm.condition_to_msg(self.endpoint.condition))
                self.published[rc.TOPIC_TRIAL_CONDITION] += 1
            self.get_logger().info(f'{EventKind(event.kind).name} trial {event.trial_index} '
                                   f'sample {event.sample}: {event.detail}')
        if reply.rollback_sample >= 0:
            first = reply.rollback_sample + 1
        else:
            first = block.first_sample + block.steps
        self.pub_reply.publish(mm.reply_to_msg(reply, first))
        self.published[rc.TOPIC_RESISTANCE_BLOCK] += 1
        if reply.command == Command.STOP:
            self.finished = True

    def _publish_samples(self, out) -> None:
        # one message object per topic, refilled per sample: publish() serializes it at once,
        # and building three messages with headers 10 000 times a second is a real cost
        g, x, r = self._msg_gauge, self._msg_position, self._msg_resistance
        ns = out.sample
        for j in range(len(ns)):
            t = ns[j] * mm.NS_PER_SAMPLE
            sec, nsec = t // 1_000_000_000, t % 1_000_000_000
            counter = out.counter[j]
            g.header.stamp.sec = x.header.stamp.sec = r.header.stamp.sec = sec
            g.header.stamp.nanosec = x.header.stamp.nanosec = r.header.stamp.nanosec = nsec
            g.sample_index = x.sample_index = r.sample_index = counter
            g.force_n = out.force_n[j]
            g.bridge_signal_mv_per_v = out.bridge_mv_v[j]
            self.pub_gauge.publish(g)
            x.position_m = out.position_m[j]
            self.pub_position.publish(x)
            r.solenoid_holding = bool(out.holding[j])
            (r.f_resistance_n, r.f_offset_n, r.f_magnet_n, r.f_vibration_n,
             r.f_end_n) = out.resistance[j].tolist()
            self.pub_resistance.publish(r)
        k = len(ns)
        for topic in (rc.TOPIC_STRAIN_GAUGE, rc.TOPIC_POSITION, rc.TOPIC_RESISTANCE):
            self.published[topic] += k

    # --- services --------------------------------------------------------------------------------
    def _answer(self, response, action):
        try:
            response.message = action()
            response.accepted = True
        except CommandRejected as why:
            response.accepted = False
            response.message = str(why)
        self.get_logger().info(f'{"accepted" if response.accepted else "rejected"}: '
                               f'{response.message}')
        return response

    def _arm(self, request, response):
        return self._answer(response, lambda: self.endpoint.arm(request.threshold_n))

    def _release(self, request, response):
        return self._answer(response, self.endpoint.release)

    def _start_trial(self, request, response):
        def start():
            cond = mm.condition_from_msg(request.condition, self.config.condition())
            return self.endpoint.start_trial(cond)
        return self._answer(response, start)


def main(args=None):
    """Run the unloading device alone (the simulator runs elsewhere)."""
    return mm.spin_until_finished(DeviceNode, 'unloading_device', args)


if __name__ == '__main__':
    sys.exit(main())
