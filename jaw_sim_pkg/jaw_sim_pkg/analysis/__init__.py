"""Reading the rig's MCAP bags without ROS: trials, aligned arrays, derived measures."""
