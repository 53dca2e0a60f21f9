"""Simulated jaw unloading rig (ROS 2, Python)."""

__version__ = "0.1.0"
