"""The Dask cluster a frame range runs on: an embedded LocalCluster, or one the farm already runs.

Where it sits: hairusd.farm.schedule asks for a client here before it submits the frames.

- ``--scheduler ADDRESS`` (or Dask's own ``DASK_SCHEDULER_ADDRESS``) connects to an existing
  scheduler: anything Dask deploys on (dask-jobqueue on SLURM/PBS, Kubernetes, a ``dask scheduler``
  with ``dask worker`` processes on farm machines). Its workers need hairusd installed.
- Otherwise a LocalCluster of worker processes on this machine, sized so that frames in parallel x
  the core's threads per frame = the cores: each worker runs one frame at a time, and its core loops
  use HAIRUSD_THREADS = cores / workers threads, so the core's threads never oversubscribe the CPUs.
"""
from __future__ import annotations

import contextlib
import logging
import os
from dataclasses import dataclass

from hairusd.errors import InputError


@dataclass(frozen=True)
class LocalLayout:
    workers: int  # frames rendered at once
    threads_per_frame: int  # the core's threads in each


def available_cores() -> int:
    """The cores this process may run on (its affinity mask: a farm slot's share, not the machine's)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def local_layout(frames: int, cores: int | None = None) -> LocalLayout:
    """Frames in parallel and threads per frame for a LocalCluster on `cores` cores.

    One frame per core where there are frames enough: a frame's Python stages (stage read, scene
    filters' orchestration, image encoding) run on one core, so frames side by side use the machine
    better than one frame's threads; with fewer frames than cores, each frame gets a share of them.
    """
    cores = max(1, int(cores or available_cores()))
    workers = max(1, min(int(frames), cores))
    return LocalLayout(workers=workers, threads_per_frame=max(1, cores // workers))


def scheduler_address(explicit: str | None) -> str | None:
    """--scheduler, else Dask's configured scheduler address (DASK_SCHEDULER_ADDRESS), else None."""
    if explicit:
        return explicit
    import dask

    return dask.config.get("scheduler-address", None) or None


def warm_worker() -> None:
    """Imports what a frame needs (USD, the core, images, the scene and render layers) once per
    worker when the cluster starts, rather than inside the first frame each worker runs."""
    import hairusd.farm.tasks  # noqa: F401
    import hairusd.io.images  # noqa: F401
    import hairusd.render.frame  # noqa: F401
    import hairusd.scene.pipeline  # noqa: F401


@contextlib.contextmanager
def frame_client(frames: int, scheduler: str | None = None, cores: int | None = None):
    """Yields (client, description) for a range of `frames` frames; closes what it started."""
    from distributed import Client, LocalCluster

    address = scheduler_address(scheduler)
    if address:
        try:
            client = Client(address, timeout="20s")
        except (OSError, TimeoutError) as exc:
            raise InputError(f"--scheduler {address}: cannot connect ({exc})") from None
        try:
            client.run(warm_worker)
            yield client, f"scheduler {address}"
        finally:
            client.close()
        return
    layout = local_layout(frames, cores)
    env = {"HAIRUSD_THREADS": str(layout.threads_per_frame), "OPENBLAS_NUM_THREADS": "1"}
    cluster = LocalCluster(n_workers=layout.workers, threads_per_worker=1, processes=True,
                           dashboard_address=":0", silence_logs=logging.ERROR, env=env)
    try:
        client = Client(cluster)
        try:
            client.run(warm_worker)
            yield client, (f"local cluster: {layout.workers} worker(s) x {layout.threads_per_frame} core thread(s)")
        finally:
            client.close()
    finally:
        cluster.close()
