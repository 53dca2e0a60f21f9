"""Command-line tools of the rig that need no running rig: experiment, offline bags."""
