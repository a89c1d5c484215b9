"""Scale-out overhead: one sweep flown here and on a Dask LocalCluster, side by side.

The sweep: ``fast_forward_70`` (15 s at 512 Hz) with N repeats per variant (2 variants).
Here: one batch (numba ``prange`` over this machine's cores). On the cluster: the same
runs in chunks (``simulate_chunked``, two per worker) on a ``LocalCluster`` of W worker
processes, one thread each, on this same machine. Alternated ``--repeat`` times after a
warm-up of each (numba's cache loaded in every worker); medians, their ratio (the
distributed overhead on one machine: serialising runs and results, scheduling, the
workers sharing the cores), the cluster's start-up apart, and the results' size each
task sends back. Every distributed result is checked equal to the local one.

Usage: python benchmarks/bench_distributed.py [--repeats 10] [--workers 2] [--repeat 3]
"""

from __future__ import annotations

import argparse
import json
import pickle
import statistics
import time
from pathlib import Path

import numpy as np
from dask.distributed import Client, LocalCluster

from flapping_sil.engine.batch import simulate
from flapping_sil.engine.distributed import DaskMapper, simulate_chunked
from flapping_sil.engine.scenario import build_runs, load_scenario

SCENARIO = Path(__file__).resolve().parents[1] / "config" / "scenarios" / "fast_forward_70.yaml"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=10, help="repeats per variant (2 variants)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    scenario = load_scenario(SCENARIO)
    runs = build_runs(scenario, repeats=args.repeats)
    n, settings = scenario.n_ticks, scenario.settings()

    t0 = time.perf_counter()
    with LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True, dashboard_address=None,
                      silence_logs=40) as cluster, Client(cluster) as client:
        startup = time.perf_counter() - t0
        mapper = DaskMapper(client=client, progress=False)
        reference = simulate(runs, n, settings, progress=False)           # warm-ups
        simulate_chunked(runs, n, settings, mapper)
        local_s, dask_s = [], []
        for _ in range(args.repeat):
            t = time.perf_counter()
            simulate(runs, n, settings, progress=False)
            local_s.append(time.perf_counter() - t)
            t = time.perf_counter()
            result = simulate_chunked(runs, n, settings, mapper)
            dask_s.append(time.perf_counter() - t)
            assert np.array_equal(result.data, reference.data, equal_nan=True), "distributed result differs"
    chunks = 2 * args.workers
    per_task_mb = reference.data.nbytes / chunks / 1e6
    # where the overhead goes: one task's results pickled and unpickled (Dask's wire format)
    part = simulate(runs[: len(runs) // chunks], n, settings, progress=False)
    t = time.perf_counter()
    pickle.loads(pickle.dumps(part, protocol=5))
    serialise_s = (time.perf_counter() - t) * chunks
    local, dist = statistics.median(local_s), statistics.median(dask_s)
    sim_s = len(runs) * scenario.duration_s
    print(f"sweep: {len(runs)} runs x {scenario.duration_s:g} s ({n} ticks), {chunks} chunks on {args.workers} "
          f"workers; results {reference.data.nbytes / 1e6:.0f} MB ({per_task_mb:.0f} MB per task)")
    print(f"  here (one batch, all cores)   median {local:.3f} s  (min {min(local_s):.3f}, max {max(local_s):.3f}); "
          f"{sim_s / local:.0f} sim-s per s")
    print(f"  LocalCluster                  median {dist:.3f} s  (min {min(dask_s):.3f}, max {max(dask_s):.3f}); "
          f"{sim_s / dist:.0f} sim-s per s")
    print(f"  overhead ratio (cluster / here): {dist / local:.2f}x; cluster start-up {startup:.2f} s (once)")
    print(f"  of which serialising every task's results once (pickle out and in, no network): {serialise_s:.3f} s")
    print(json.dumps({"benchmark": "distributed_overhead", "runs": len(runs), "workers": args.workers,
                      "local_median_s": round(local, 4), "cluster_median_s": round(dist, 4),
                      "ratio": round(dist / local, 3), "startup_s": round(startup, 3),
                      "serialise_s": round(serialise_s, 4)}))


if __name__ == "__main__":
    main()
