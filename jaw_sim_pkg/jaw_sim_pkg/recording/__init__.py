"""
The one home of the rig's recording format: channels, writer, reader, recovery.

``format`` (no ROS) declares every channel, event code and metadata name; ``messages``
builds every rig message (a message object, or its values for ``cdr``); ``mcap_writer``
writes bags as rosbag2's MCAP plugin does; ``recover`` turns a killed bag into a complete
one.  Readers of bags (analysis, diagnosis, summary, replay) build on these.
"""
