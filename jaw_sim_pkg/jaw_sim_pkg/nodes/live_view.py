"""
Live view: the rig's topics on a Foxglove WebSocket server, for watching a trial in Foxglove.

    rig --ros-args -p live_view:=true -p live_view_port:=8765

then in Foxglove: Open connection, Foxglove WebSocket, ``ws://localhost:8765``, and import the
layout ``share/jaw_sim_pkg/config/foxglove_layout.json`` (force and position against time,
the trial events).

The view is one more node in the rig's process.  It subscribes to the sensor, resistance,
event, jaw-state and trial-condition topics, takes each message as the CDR bytes it arrived
in (as the recorder does), and forwards, unchanged, the first message of each stream in
each display period (1 / ``DISPLAY_RATE_HZ`` of simulated time, from the header stamp), so a
10 kHz sensor reaches Foxglove as every 10th sample and a dropped sample only moves the
period's pick to the next; events and conditions all go out.  Each channel carries the
bag's ``ros2msg`` schema (``mcap_bag.message_definition``) and ``cdr`` encoding, so
Foxglove decodes the live stream exactly as it decodes the bags.  Its subscriptions are
best effort and keep the last few messages only: a slow viewer drops display samples,
never the rig's own (the lockstep and the recorder have reliable
subscriptions of their own, and no number of the rig depends on this node).

The server listens on 127.0.0.1 only (``LIVE_VIEW_HOST``); to watch from another machine,
forward the port (``ssh -L 8765:localhost:8765 rig-host``).
"""

from __future__ import annotations

import argparse
import json
import time

import foxglove
import foxglove.layouts as fl
from foxglove.websocket import Capability
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..recording import messages as msgs
from ..recording.mcap_writer import message_definition, type_name
from ..recording import format as fmt
from ..rig import config as rc
from . import messages as mm

# 1 kHz gives ~30 points over the ~30 ms from release to impact, and stays far below what a
# Foxglove plot draws smoothly; the 10 kHz sensors are thinned 10:1.
DISPLAY_RATE_HZ = 1000.0
LIVE_VIEW_HOST = '127.0.0.1'
CLOSE_GRACE_S = 0.2
SUBPROTOCOL = 'foxglove.sdk.v1'     # what foxglove-sdk 0.30 speaks (foxglove.websocket.v1's heir)

DISPLAY_PERIOD_NS = int(round(1e9 / DISPLAY_RATE_HZ))

# Streamed topics: True = thinned to the display rate, False = every message (low rate)
_THINNED = {
    fmt.STRAIN_GAUGE.topic: True,
    fmt.POSITION.topic: True,
    fmt.RESISTANCE.topic: True,
    fmt.JAW_STATE.topic: True,
    fmt.EVENTS.topic: False,
    fmt.TRIAL_CONDITION.topic: False,
}
LIVE_TOPICS = tuple(_THINNED)

_VIEW_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=20,
                       reliability=ReliabilityPolicy.BEST_EFFORT,
                       durability=DurabilityPolicy.VOLATILE)
_CONDITION_QOS = mm.LATCHED       # the current condition also for a late start of the view


def schema_of(topic: str) -> foxglove.Schema:
    """Return the bag's schema of ``topic``: type name, ros2msg text with dependencies."""
    full = type_name(msgs.TOPIC_TYPES[topic])
    return foxglove.Schema(name=full, encoding='ros2msg',
                           data=message_definition(full).encode())


class _Listener:
    """Re-send the latched trial condition to each client that subscribes to it."""

    def __init__(self, view: 'LiveViewNode'):
        self._view = view

    def on_subscribe(self, client, channel) -> None:
        if channel.topic == fmt.TRIAL_CONDITION.topic and self._view.last_condition:
            data, t = self._view.last_condition
            self._view.channels[fmt.TRIAL_CONDITION.topic].log(data, log_time=t)


class _Forwarder:
    """
    One topic's stream to Foxglove: thinned to the display rate, and counted (``count``).

    The subscription's callback is ``forward``; each message arrives as its CDR bytes.
    """

    def __init__(self, view: 'LiveViewNode', topic: str):
        self.view = view
        self.topic = topic
        self.channel = view.channels[topic]
        self.thinned = _THINNED[topic]
        self.stamped = topic != fmt.TRIAL_CONDITION.topic
        self.count = 0              # messages forwarded
        self._last_period = -1

    def forward(self, data: bytes) -> None:
        """Log ``data`` on the Foxglove channel unless its display period has one already."""
        view = self.view
        if view.server is None:
            return
        if self.stamped:
            t = msgs.cdr_stamp_ns(data)
            if self.thinned:
                period = t // DISPLAY_PERIOD_NS
                if period == self._last_period:
                    return
                self._last_period = period
            view.sim_time_ns = max(view.sim_time_ns, t)
        else:           # the condition has no stamp: the latest simulated time seen
            t = view.sim_time_ns
            view.last_condition = (data, t)
        self.channel.log(data, log_time=t)
        self.count += 1
        if self.topic == fmt.JAW_STATE.topic:
            view.server.broadcast_time(t)


class LiveViewNode(Node):
    """Forward the rig's topics, thinned to the display rate, to a Foxglove WebSocket server."""

    def __init__(self, port: int, name: str = 'live_view', **kwargs):
        super().__init__(name, **kwargs)
        self.context_fg = foxglove.Context()
        self.channels = {t: foxglove.Channel(t, schema=schema_of(t), message_encoding='cdr',
                                             context=self.context_fg) for t in LIVE_TOPICS}
        self.last_condition = None
        self.sim_time_ns = 0            # the latest stamp forwarded [ns]
        try:
            self.server = foxglove.start_server(
                name='jaw_rig', host=LIVE_VIEW_HOST, port=port, context=self.context_fg,
                capabilities=[Capability.Time], server_listener=_Listener(self))
        except Exception as error:   # the SDK raises its own error type for a taken port
            self.destroy_node()
            raise rc.ConfigError(f'live_view_port = {port}: the live view cannot listen on '
                                 f'{LIVE_VIEW_HOST}:{port} ({error}); choose another port, '
                                 'or 0 for any free one.') from None
        self.port = self.server.port
        self._forwarders = [_Forwarder(self, topic) for topic in LIVE_TOPICS]
        for fw in self._forwarders:
            qos = _CONDITION_QOS if fw.topic == fmt.TRIAL_CONDITION.topic else _VIEW_QOS
            self.create_subscription(msgs.TOPIC_TYPES[fw.topic], fw.topic, fw.forward, qos,
                                     raw=True)
        self.get_logger().info(
            f'live view: Foxglove WebSocket on ws://{LIVE_VIEW_HOST}:{self.port} '
            f'({", ".join(LIVE_TOPICS)}; at most {DISPLAY_RATE_HZ:g} Hz each)')

    @property
    def forwarded(self) -> dict:
        """Messages forwarded to Foxglove per topic (re-sent conditions not counted)."""
        return {fw.topic: fw.count for fw in self._forwarders}

    def close(self) -> None:
        """Stop the WebSocket server (safe to call twice)."""
        if self.server is not None:
            # the server sends from its own thread: give a watching client the trial's last
            # messages (TRIAL_DONE) before the connection closes
            if any(ch.has_sinks() for ch in self.channels.values()):
                time.sleep(CLOSE_GRACE_S)
            self.server.stop()
            self.server = None


# --- the Foxglove layout shipped with the package ------------------------------------------
LAYOUT_FILE = 'foxglove_layout.json'      # jaw_sim_pkg/config/, installed to share/.../config


def _series(path: str, label: str):
    return fl.PlotSeries(value=path, label=label, timestamp_method='headerStamp')


def layout():
    """
    Return the live view's Foxglove layout: force and position against time, the events.

    Time on every plot is the messages' header stamp (simulated time), so a bag opened in
    Foxglove shows the same plots as the live stream.
    """
    force = fl.PlotPanel(title='force [N]', config=fl.PlotConfig(
        paths=[_series(f'{fmt.STRAIN_GAUGE.topic}.force_n', 'strain gauge (bite force)'),
               _series(f'{fmt.RESISTANCE.topic}.f_resistance_n', 'Fresistance (device)'),
               _series(f'{fmt.JAW_STATE.topic}.f_output_n', 'Foutput (model, incisors)')],
        y_axis_label='N', show_legend=True, legend_display='top'))
    position = fl.PlotPanel(title='position [m]', config=fl.PlotConfig(
        paths=[_series(f'{fmt.POSITION.topic}.position_m', 'lower bar (position sensor)'),
               _series(f'{fmt.JAW_STATE.topic}.mandible_position_m', 'mandible (model)')],
        y_axis_label='m', show_legend=True, legend_display='top'))
    events = fl.StateTransitionsPanel(title='trial events', config=fl.StateTransitionsConfig(
        paths=[fl.StateTransitionsSeries(value=f'{fmt.EVENTS.topic}.event', label='event',
                                         timestamp_method='headerStamp')],
        show_points=True))
    last_event = fl.RawMessagesPanel(title='last event', config=fl.RawMessagesConfig(
        topic_path=fmt.EVENTS.topic, expansion='all'))
    condition = fl.RawMessagesPanel(title='trial condition', config=fl.RawMessagesConfig(
        topic_path=fmt.TRIAL_CONDITION.topic, expansion='all'))
    side = fl.SplitContainer(direction='column', items=[
        fl.SplitItem(proportion=1, content=last_event),
        fl.SplitItem(proportion=1, content=condition)])
    plots = fl.SplitContainer(direction='column', items=[
        fl.SplitItem(proportion=3, content=force),
        fl.SplitItem(proportion=3, content=position),
        fl.SplitItem(proportion=1, content=events)])
    return fl.Layout(content=fl.SplitContainer(direction='row', items=[
        fl.SplitItem(proportion=3, content=plots), fl.SplitItem(proportion=1, content=side)]))


def layout_json() -> str:
    """Return the layout as the text of ``config/foxglove_layout.json`` (indented, sorted)."""
    return json.dumps(json.loads(layout().to_json()), indent=2, sort_keys=True) + '\n'


def main(argv=None) -> int:
    """Write the Foxglove layout: ``python -m jaw_sim_pkg.nodes.live_view --layout FILE``."""
    ap = argparse.ArgumentParser(
        prog='python -m jaw_sim_pkg.nodes.live_view',
        description='Write the Foxglove layout of the rig\'s live view (import it in Foxglove: '
                    'Layouts, Import from file).')
    ap.add_argument('--layout', required=True, metavar='FILE',
                    help=f'where to write the layout JSON (the package ships {LAYOUT_FILE})')
    args = ap.parse_args(argv)
    with open(args.layout, 'w') as f:
        f.write(layout_json())
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
