"""Dask for every experiment built on the engine: a client, and results collected as they come.

By default a local cluster with one single-threaded worker process per CPU this process may use
(``os.sched_getaffinity``); the parent only waits, so it does not compete with them. With
``scheduler`` an existing Dask cluster (``tcp://host:8786``). The paper's bed ensembles
(:mod:`dem.bed.ensemble`) and the wet layer's campaigns (:mod:`dem.wetlayer.campaign`) both run
their tasks through these two functions.
"""

from __future__ import annotations

import contextlib

__all__ = ["dask_client", "collect"]


@contextlib.contextmanager
def dask_client(scheduler: str | None = None, n_workers: int | None = None):
    """A Dask client: of an existing cluster (``scheduler``), or of a local one with one
    single-threaded worker process per available CPU (``n_workers`` to choose)."""
    from dask.distributed import Client, LocalCluster

    from .threads import available_cpus

    if scheduler:
        client = Client(scheduler)
        try:
            yield client
        finally:
            client.close()
        return
    n = n_workers or available_cpus()
    # the dashboard on a free port: two runs side by side do not fight over 8787 (and warn)
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                           dashboard_address=":0", silence_logs=40)
    client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


def collect(client, futures, desc: str, progress: bool) -> list:
    """The futures' results in the order they finish, with a progress bar named ``desc``."""
    from dask.distributed import as_completed
    from tqdm.auto import tqdm

    out = []
    bar = tqdm(total=len(futures), desc=desc, unit=desc.rstrip("s"), disable=not progress)
    for fut in as_completed(futures):
        out.append(fut.result())
        bar.update()
    bar.close()
    return out
