"""Batches of offline closed loops: :mod:`.engine` (where the tasks run: here, on local
processes or on Dask), :mod:`.sweep` with its :mod:`.sweep_spec` and :mod:`.sweep_map`
(parameter sweeps and their robustness maps), :mod:`.tune` with its :mod:`.tune_spec` and
:mod:`.tune_output` (robust gain tuning), and :mod:`.errors` (their one error class). No ROS
here.
"""
