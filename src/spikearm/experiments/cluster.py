"""Many independent runs on a Dask cluster: a local one of one process per core by default, or
any running scheduler by its address. Results come back in the order asked, whatever the number
of workers; a worker that dies has its runs rerun elsewhere."""

from ..progress import bar

RETRIES = 2
"""Times a run is retried after its worker died."""


def check_scheduler(scheduler: str) -> None:
    if not (scheduler == "local" or (isinstance(scheduler, str) and scheduler.startswith("tcp://"))):
        raise ValueError(f"scheduler {scheduler!r}: use local or tcp://HOST:PORT (a running Dask scheduler)")


def run_all(fn, calls, scheduler="local", workers=None, desc="runs", progress=False, on_result=None) -> list:
    """`fn(*args)` for every `args` in `calls`, on the cluster; `on_result(index, result)` as each
    one finishes (e.g. to keep it); returns the results in the order of `calls`."""
    from distributed import Client, LocalCluster, as_completed

    check_scheduler(scheduler)
    calls = list(calls)
    results = [None] * len(calls)
    if not calls:
        return results
    cluster = None
    if scheduler == "local":
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
    client = Client(cluster if cluster is not None else scheduler)
    try:
        futures = {client.submit(fn, *args, pure=False, retries=RETRIES): k for k, args in enumerate(calls)}
        for future in bar(as_completed(futures), total=len(futures), desc=desc, unit="run", show=progress,
                           leave=False):
            k = futures[future]
            results[k] = future.result()
            if on_result is not None:
                on_result(k, results[k])
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return results
