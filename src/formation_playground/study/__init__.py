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
