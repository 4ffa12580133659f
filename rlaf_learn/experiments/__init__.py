"""Experiments: training runs in run folders, comparison grids, statistics, reports, plots.

The top of the pipeline below the CLI: :mod:`~rlaf_learn.experiments.config` says
what a run is, :mod:`~rlaf_learn.experiments.train` runs one method on one task
into a run folder (its claims in :mod:`~rlaf_learn.experiments.run_folder`, with
:mod:`~rlaf_learn.experiments.checkpoint`, :mod:`~rlaf_learn.experiments.run_files`,
...); for a comparison,
:mod:`~rlaf_learn.experiments.grid` is the job model and the folder layout,
:mod:`~rlaf_learn.experiments.backends` runs jobs (local processes, Ray),
:mod:`~rlaf_learn.experiments.compare` drives a grid and installs its runs,
:mod:`~rlaf_learn.experiments.curves` reads them back,
:mod:`~rlaf_learn.experiments.stats`, :mod:`~rlaf_learn.experiments.report` and
:mod:`~rlaf_learn.experiments.plots` summarise them, and
:mod:`~rlaf_learn.experiments.reproduce` checks the paper's claims with them.
"""
