"""Physics core of igp_sim: gear geometry, trapped cells, pressure model and solvers.

Pure numpy/scipy; nothing here imports ROS.
"""
