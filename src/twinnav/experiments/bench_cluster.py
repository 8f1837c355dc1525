"""``twinnav bench cluster``: the execution layer's cost, Ray against the local pool.

1. Per-task overhead: the round trip of a trivial task (submit, run, result) one at a time on a
   warm backend, median over many tasks: the pool with one worker, a local Ray node.
2. Throughput: a small batch of td3 missions (the reproduction's unit of work) in missions/s on
   the pool, one local Ray node and two (1 CPU each; ``ray.cluster_utils.Cluster``).
Needs the ``ray`` extra; prints figures, asserts nothing.
"""

from __future__ import annotations

import statistics
import time

from twinnav.errors import UserError
from twinnav.experiments.execution import PROBE_FN, PoolBackend, RayBackend, Task, run_tasks
from twinnav.io import write_json


def _round_trips(backend, n: int) -> list[float]:
    times = []
    for i in range(n):
        t0 = time.perf_counter()
        h = backend.submit(Task(f"p{i}", PROBE_FN, {"value": i}), None, "bench", 1)
        backend.result(h)
        times.append(time.perf_counter() - t0)
    return times


def _missions(n: int, first: int = 0) -> list[Task]:
    return [
        Task(
            f"m{s}",
            "twinnav.experiments.reproduce:mission_task",
            {
                "scenario": "test-static",
                "method": "td3",
                "seed": s,
                "reality": "default",
                "model": None,
                "retrain_seconds": 1.0,
            },
        )  # fmt: skip
        for s in range(first, first + n)
    ]


def _rate(backend, n: int, warm: int) -> dict:
    """missions/s of ``n`` missions after ``warm`` missions started the workers (and loaded the
    model in each); the backend stays open between the two batches."""
    run_tasks(_missions(warm, first=1000), backend, close=False)
    t0 = time.perf_counter()
    outs = run_tasks(_missions(n), backend, close=False)
    wall = time.perf_counter() - t0
    where = sorted({o.worker.get("node_id") or o.worker.get("pid") for o in outs}, key=str)
    return {"missions": n, "wall_s": wall, "missions_per_s": n / wall, "workers": len(where)}


def main(args) -> int:
    try:
        import ray
        from ray.cluster_utils import Cluster
    except ImportError:
        raise UserError("bench cluster: needs Ray (pip install 'twinnav[ray]')") from None

    n_trip = 10 if args.quick else 50
    n_miss = 2 if args.quick else 6
    res = {}
    pool = PoolBackend(1)
    _round_trips(pool, 2)  # start the worker
    res["pool_overhead_ms"] = 1000 * statistics.median(_round_trips(pool, n_trip))
    pool.close()
    print(f"per-task round trip, pool (1 worker):  {res['pool_overhead_ms']:.2f} ms (median)")
    for w in (1, 2):
        pool = PoolBackend(w)
        r = _rate(pool, n_miss, w)
        pool.close()
        res[f"pool_{w}_workers"] = r
        print(f"{n_miss} td3 missions, pool {w} worker(s): {r['missions_per_s']:.3f} missions/s")
    mem = 100 * 2**20
    cluster = Cluster(
        initialize_head=True, head_node_args={"num_cpus": 1, "object_store_memory": mem}
    )
    ray.init(address=cluster.address)
    try:
        backend = RayBackend(cluster.address)
        _round_trips(backend, 2)
        res["ray_overhead_ms"] = 1000 * statistics.median(_round_trips(backend, n_trip))
        print(f"per-task round trip, Ray (1 node):     {res['ray_overhead_ms']:.2f} ms (median)")
        for nodes in (1, 2):
            if nodes == 2:
                cluster.add_node(num_cpus=1, object_store_memory=mem)
                cluster.wait_for_nodes()
            r = _rate(backend, n_miss, nodes)
            res[f"ray_{nodes}_nodes"] = r
            print(
                f"{n_miss} td3 missions, Ray {nodes} node(s): {r['missions_per_s']:.3f} missions/s"
            )
    finally:
        ray.shutdown()
        cluster.shutdown()
    if getattr(args, "json", None):
        write_json(args.json, res)
    return 0
