"""Moved to ``jaw_sim_pkg.recording.mcap_writer`` (the one home of the bag format)."""

from ..recording.mcap_writer import (McapBagWriter, RecordingError,  # noqa: F401
                                     message_definition, type_hash, type_name)
