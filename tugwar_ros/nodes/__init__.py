"""ROS 2 nodes of the lab: field generator, swimmer simulator, selector."""
