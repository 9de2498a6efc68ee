"""Controllers of the plant (ROS-free laws) and their registration in the node graph."""
