"""manip's built-in grasp databases (data; installed as ``manip_grasps``)."""
