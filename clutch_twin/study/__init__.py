"""Studies on the in-process bench: sweeps and designs of experiments, fits to measured bags.

:mod:`.task` is what one point does (runs in a worker), :mod:`.designs` turns
``--vary`` axes into points, :mod:`.backends` runs points on a local process
pool or a Dask cluster, :mod:`.fit` fits free parameters to a measured bag.
``clutch-twin sweep`` lives in :mod:`clutch_twin.bench.sweep`.
"""
