"""ROS 2 nodes: thin adapters over igp_sim.core and igp_sim.recording, one node per module."""
