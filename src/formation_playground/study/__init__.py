"""Study tools: the paper's figures, parameter sweeps, Monte Carlo and the linear-σ
baseline, run in parallel on local processes or on a Dask distributed cluster.

One concept per module:

- ``executors``: where tasks run (in-process, local processes, Dask);
- ``store``: the append-only results file that makes batches resumable;
- ``batch``: run keyed tasks through an executor into a store, skipping finished ones;
- ``outcome``: one simulation turned into a flat row of metrics (failures included);
- ``grid``: the validated sweep specification and the scenarios of its points;
- ``sweep``: a sweep over a grid, its table and its trade-off figures;
- ``montecarlo``: random initial conditions, their statistics and worst cases;
- ``figures``: the matplotlib figures (paper's Fig. 1/2, errors, sweep, histograms).
"""

#: Default wall-time limit of one run, s. A run can stall without diverging: with a linear σ
#: the thrust direction can cross f_d3 = 0 between two output samples (where DOP853 checks
#: it), and near the singularity of (17b) the adaptive step shrinks without end. The limit
#: turns that into a recorded failure instead of a hung batch.
DEFAULT_TIMEOUT = 300.0
