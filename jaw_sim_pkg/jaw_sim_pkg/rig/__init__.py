"""
The rig's core, without rclpy: subject, jaw simulator, unloading device, lockstep, config.

The ROS nodes in ``jaw_sim_pkg.nodes`` are thin adapters over these classes;
``lockstep.run_offline`` drives the same classes in-process through the same blocks.
"""
