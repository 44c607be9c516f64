#!/usr/bin/env python3
"""A prefilter sweep as a Monte Carlo study on Dask.

Seven prefilter designs (and the `none` baseline) on the paper-vehicle
scenario, the same seeds for every design: the seeds are split into shards,
the shards mapped over the cluster's workers and the per-run errors gathered
into the table `kestrel compare` prints. The same study is then run in this
process alone, and the two results are checked to be identical, bit for bit.

    pip install ./crates/kestrel-py dask distributed
    python examples/python/prefilter_sweep.py --runs 20

To run it on a real cluster, replace the two LocalCluster lines in main()
with the scheduler's address (every worker needs the kestrel package):

    client = Client("tcp://scheduler-host:8786")

or give `--scheduler tcp://scheduler-host:8786`.
"""

import argparse
import time

import numpy as np
from dask.distributed import Client, LocalCluster

from kestrel import sim

SPECS = ["butter:2:5", "butter:2:10", "butter:4:10", "bessel:4:10", "cheby1:2:1:10", "ma:5",
         "fir:31:10"]


def identical(a, b):
    """Whether two study results are equal bit for bit."""
    rows = all(ra["rms_mean_m"] == rb["rms_mean_m"] and ra["rms_ci95_m"] == rb["rms_ci95_m"]
               for ra, rb in zip(a["rows"], b["rows"]))
    runs = all(np.array_equal(a["per_run"][s]["rms"], b["per_run"][s]["rms"]) for s in a["per_run"])
    return rows and runs


def main():
    ap = argparse.ArgumentParser(description="prefilter sweep on Dask")
    ap.add_argument("--scenario", default="paper-vehicle")
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--scheduler", help="address of a running Dask scheduler")
    ap.add_argument("--no-local", action="store_true", help="skip the single-process check")
    a = ap.parse_args()

    if a.scheduler:
        client = Client(a.scheduler)
    else:
        cluster = LocalCluster(n_workers=a.workers, threads_per_worker=1, dashboard_address=None)
        client = Client(cluster)
    workers = len(client.scheduler_info()["workers"])

    t = time.perf_counter()
    res = sim.study(a.scenario, SPECS, runs=a.runs, seed=1, client=client)
    wall_dask = time.perf_counter() - t
    print(sim.format_table(res))
    print(f"\nDask: {workers} workers, {res['shards']} shards of {res['shard_size']} seeds, "
          f"{wall_dask:.1f} s")

    if not a.no_local:
        t = time.perf_counter()
        local = sim.study(a.scenario, SPECS, runs=a.runs, seed=1)
        wall_local = time.perf_counter() - t
        same = identical(res, local)
        print(f"single process: {wall_local:.1f} s; identical to the Dask result: {same}")
        if not same:
            raise SystemExit("the Dask and single-process results differ")
    client.close()


if __name__ == "__main__":
    main()
