"""Design studies: many design points of the pump, their steady-state metrics, optimisation.

``space`` (what is varied, grid or Latin hypercube), ``life`` (one tooth pair's life with the
compiled integrator), ``grooves`` (models per geometry, groove tables clipped from the cells'
sections), ``metrics`` (one point's row), ``executors`` (local processes, Dask), ``store``
(the resumable Parquet file), ``sweep`` (running a study), ``optimize`` (scipy's differential
evolution on the same executors), ``plots`` (figures and the Markdown report). No ROS; the
command line is ``igp_sim/cli/study_commands.py``, the guide ``docs/design_studies.md``.
"""
