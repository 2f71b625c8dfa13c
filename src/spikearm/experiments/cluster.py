"""Many independent runs on a Dask cluster: a local one of one process per core by default, or
any running scheduler by its address; or on threads of this process (`threads`: the compiled
loops release the GIL). Results come back in the order asked, whatever the number of workers; a
Dask worker that dies has its runs rerun elsewhere."""

import os
from concurrent.futures import ThreadPoolExecutor
from concurrent.futures import as_completed as threads_completed

from ..progress import bar

RETRIES = 2
"""Times a run is retried after its worker died."""
SCHEDULERS = ("local", "threads")
"""Besides a running scheduler's address: a local Dask cluster of processes, or threads here."""


def check_scheduler(scheduler: str) -> None:
    if not (scheduler in SCHEDULERS or (isinstance(scheduler, str) and scheduler.startswith("tcp://"))):
        raise ValueError(f"scheduler {scheduler!r}: use local, threads or tcp://HOST:PORT (a running Dask scheduler)")


def run_all(fn, calls, scheduler="local", workers=None, desc="runs", progress=False, on_result=None) -> list:
    """`fn(*args)` for every `args` in `calls`, on the cluster; `on_result(index, result)` as each
    one finishes (e.g. to keep it); returns the results in the order of `calls`."""
    from distributed import Client, LocalCluster, as_completed

    check_scheduler(scheduler)
    calls = list(calls)
    results = [None] * len(calls)
    if not calls:
        return results
    if scheduler == "threads":
        pool = ThreadPoolExecutor(workers or os.cpu_count())
        try:
            futures = {pool.submit(fn, *args): k for k, args in enumerate(calls)}
            _collect(threads_completed(futures), futures, results, desc, progress, on_result)
        finally:
            pool.shutdown(cancel_futures=True)  # a failed run: the others not yet started are dropped
        return results
    cluster = None
    if scheduler == "local":
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
    client = Client(cluster if cluster is not None else scheduler)
    try:
        futures = {client.submit(fn, *args, pure=False, retries=RETRIES): k for k, args in enumerate(calls)}
        _collect(as_completed(futures), futures, results, desc, progress, on_result)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return results


def _collect(finished, futures, results, desc, progress, on_result) -> None:
    """Each future's result into `results` at its index as `finished` yields it."""
    for future in bar(finished, total=len(futures), desc=desc, unit="run", show=progress, leave=False):
        k = futures[future]
        results[k] = future.result()
        if on_result is not None:
            on_result(k, results[k])
