"""Sweeps: a grid of scenario key paths run on local processes or a Dask cluster, into Parquet.

:mod:`~mjquad.sweep.grid` (sweep files, points, scenario hashes), :mod:`~mjquad.sweep.executors`
(local processes, Dask), :mod:`~mjquad.sweep.table` (the Parquet table), :mod:`~mjquad.sweep.runner`
(one sweep, resumable), :mod:`~mjquad.sweep.plot` (t_c and status against a swept delay),
:mod:`~mjquad.sweep.maps` and :mod:`~mjquad.sweep.mapplot` (2-D robustness maps, ``mjquad map``),
:mod:`~mjquad.sweep.claims` (the thesis's qualitative claims tested on a map's rows).
"""
