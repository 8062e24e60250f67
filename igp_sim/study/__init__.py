"""Design studies: many design points of the pump, their steady-state metrics, optimisation,
sensitivity and tolerances.

``space`` (what is varied, grid or Latin hypercube, generated lazily), ``relative`` (groove
edges in modules or base pitches), ``limits`` (how big a study may be), ``life`` (one tooth
pair's life with the compiled integrator), ``grooves`` (models per geometry, groove tables
clipped from the cells' sections), ``metrics`` (one point's row), ``executors`` (local
processes, Dask), ``store`` (the resumable Parquet file) and ``provenance`` (its version
record), ``sweep`` (running a study), ``optimize`` (scipy's differential evolution, pymoo's
NSGA-II for several objectives, on the same executors), ``sensitivity`` (Morris, Sobol with
SALib), ``tolerance`` (distributions to metric distributions and exceedance probabilities),
``plots`` and ``study_reports`` (figures and the Markdown reports). No ROS; the command line
is ``igp_sim/cli/study_commands.py``, the guide ``docs/design_studies.md``.
"""
