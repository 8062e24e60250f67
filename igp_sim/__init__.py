"""igp_sim: trapped-oil pressure of an involute internal gear pump as a ROS 2 sensor stream.

``igp_sim.core`` is the physics (numpy/scipy only); ``igp_sim.nodes`` are thin ROS 2 adapters;
``igp_sim.recording`` reads and writes MCAP; ``igp_sim.cli`` is the ``igp-sim`` command line.
"""

__version__ = '0.1.0'
