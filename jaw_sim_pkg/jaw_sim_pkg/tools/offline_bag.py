"""Moved to ``jaw_sim_pkg.recording.offline`` (the one home of the bag format)."""

from ..recording.offline import MEASUREMENT_TOPICS, messages, write  # noqa: F401
