"""`spikearm yield` on a local Dask cluster of 1 and of 2 worker processes, side by side in one run:
wall time, instances per second and the speed-up (the yields themselves must be identical)."""

import argparse
import time

import numpy as np

from spikearm.experiments.montecarlo import BiasAxis, run_yield


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--network", default="comparator")
    ap.add_argument("--instances", type=int, default=40)
    ap.add_argument("--bias", default="2:DESC_IGAIN_P=0,15:25:5")
    args = ap.parse_args()
    axes = [BiasAxis.parse(args.bias)]
    run_yield(args.network, axes, 2, workers=1)  # compile (or load) the kernels once, outside the timing
    times, results = {}, {}
    for workers in (1, 2):
        t = time.perf_counter()
        results[workers] = run_yield(args.network, axes, args.instances, workers=workers)
        times[workers] = time.perf_counter() - t
    n = args.instances * len(axes[0].fines)
    for workers, s in times.items():
        print(f"{workers} worker(s): {s:6.1f} s, {n / s:5.2f} instances/s")
    print(f"speed-up of 2 workers over 1: {times[1] / times[2]:.2f}x; yields identical: "
          f"{np.array_equal(results[1].ok, results[2].ok)}")


if __name__ == "__main__":
    main()
