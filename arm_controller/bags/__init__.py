"""Run bags (rosbag2 layout, MCAP storage): read, write, recover, and what a bag says of its run."""
