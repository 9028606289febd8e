"""Where simulations run: in this process, or as Dask tasks (`dask.distributed`).

One code path for `simulate` and `power`: the work is a list of independent tasks (one
session, or one simulated study), each a pure function of its inputs and seed, so the results
are the same bits whichever executor runs them and in whatever order they finish.

- ``jobs == 1`` and no scheduler: the tasks run here, one after another.
- ``jobs > 1``: an embedded `LocalCluster` of `jobs` single-threaded worker processes, started
  and stopped with the command.
- ``scheduler="tcp://HOST:8786"``: an existing Dask cluster (e.g. on SLURM through
  dask-jobqueue); its workers must have lfdtui installed (the same version).

Results are handed back as each task finishes, so the caller can store every finished task at
once: a worker that dies loses only the task it was running, which Dask runs again elsewhere.
Every task pins BLAS to one thread in its worker (threadpoolctl): two worker processes on two
cores, each with a BLAS pool as wide as the machine, fight over the cores (the bench page's
"Throughput" section, docs/development/bench.md, has the measurement).
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any

from lfdtui.errors import LfdError

_PINNED = False


def pin_blas_threads() -> None:
    """Limit BLAS/OpenMP pools of this process to one thread (once per process).

    threadpoolctl limits the libraries loaded so far, so scipy's optimiser (which brings its
    own OpenBLAS, and is otherwise imported on the first fit) is imported first."""
    global _PINNED
    if not _PINNED:
        import scipy.optimize  # noqa: F401 - loads scipy's BLAS so that it is limited too
        from threadpoolctl import threadpool_limits

        threadpool_limits(limits=1)
        _PINNED = True


def default_jobs() -> int:
    """Worker processes of the embedded cluster when not told: one per core."""
    return max(
        1,
        len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1),
    )


class InlineExecutor:
    """Runs every task in this process, in order."""

    workers = 1
    where = "this process"

    def on_every_worker(self, fn: Callable[[], Any]) -> None:
        fn()

    def run(self, fn: Callable, items: Sequence[Any]) -> Iterator[tuple[int, Any]]:
        """Yield ``(index, fn(item))`` for every item."""
        for index, item in enumerate(items):
            yield index, fn(item)


class DaskExecutor:
    """Runs tasks on a Dask cluster and yields their results as they finish."""

    def __init__(self, client, where: str):
        self.client = client
        self.where = where

    @property
    def workers(self) -> int:
        return max(1, len(self.client.scheduler_info().get("workers", {})))

    def on_every_worker(self, fn: Callable[[], Any]) -> None:
        """Run `fn()` once on every current worker (e.g. to import and build before timing)."""
        self.client.run(fn)

    def run(self, fn: Callable, items: Sequence[Any]) -> Iterator[tuple[int, Any]]:
        """Yield ``(index, fn(item))`` in the order the tasks finish."""
        from dask.distributed import as_completed

        futures = self.client.map(fn, list(items), pure=False)
        index_of = {future.key: i for i, future in enumerate(futures)}
        for future in as_completed(futures):
            result = future.result()
            yield index_of[future.key], result
            future.release()


@contextmanager
def open_executor(
    jobs: int = 1, scheduler: str | None = None
) -> Iterator[InlineExecutor | DaskExecutor]:
    """The executor for `jobs` local workers, or the cluster at `scheduler` (see the module)."""
    if scheduler is None and jobs <= 1:
        pin_blas_threads()
        yield InlineExecutor()
        return
    from dask.distributed import Client, LocalCluster

    cluster = None
    try:
        if scheduler is not None:
            client = Client(scheduler, timeout="20s")
            where = f"the Dask cluster at {scheduler}"
        else:
            cluster = LocalCluster(
                n_workers=jobs,
                threads_per_worker=1,
                processes=True,
                dashboard_address=":0",
                silence_logs=logging.ERROR,
            )
            client = Client(cluster)
            where = f"a local Dask cluster of {jobs} worker processes"
    except (OSError, TimeoutError) as exc:
        if cluster is not None:
            cluster.close()
        raise LfdError(
            f"cannot reach the Dask scheduler ({exc})",
            where=scheduler or "LocalCluster",
            hint="start it with: dask scheduler (and dask worker tcp://HOST:8786)",
        ) from None
    try:
        yield DaskExecutor(client, where)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
