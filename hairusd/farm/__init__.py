"""Frame ranges at farm scale: frames as Dask tasks, on this machine or on a farm's cluster.

- frames.py: ``--frames A:B[xSTEP]`` and per-frame output names (``####``, ``%04d``, ``$F4``);
- cluster.py: the Dask client (an embedded LocalCluster sized to the cores, or ``--scheduler``);
- tasks.py: what a worker runs per frame, on the stage it keeps open;
- schedule.py: submitting a range, the progress bar, resuming, and the summary with failures.
"""
