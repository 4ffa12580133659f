"""Experiments: training runs in run folders, comparison grids, statistics, reports, plots.

The top of the pipeline below the CLI: :mod:`~rlaf_learn.experiments.train` runs
one method on one task into a run folder; :mod:`~rlaf_learn.experiments.compare`
runs a grid of them; the report and plots read the folders back.
"""
