"""Pure numerical core: no ROS, no file I/O."""
