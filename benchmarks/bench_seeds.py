"""One scene over many seeds: the paper's twins as `reproduce` runs them, with totals.

Three seeds are too few for a scene whose outcome moves with any change (``test-dynamic``):
this runs `reproduce`'s own mission task (scripted operator, the shipped model, the default
reality, the default wall-clock cap) for seeds FIRST..LAST-1 and each method, on two worker
processes, and prints one line per mission and the totals (success, collisions,
retrainings). Usage::

    PYTHONPATH=src python benchmarks/bench_seeds.py [--scene test-dynamic] [--seeds 0 19]
        [--methods td3dt,hitl] [--workers 2]
"""

from __future__ import annotations

import argparse
from concurrent.futures import ProcessPoolExecutor


def _init() -> None:
    import torch

    torch.set_num_threads(1)


def _mission(job: tuple[str, str, int]) -> tuple[str, str, int, str, int, int]:
    from twinnav.experiments.reproduce import mission_task
    from twinnav.twin.retrain import RetrainSettings

    scene, method, seed = job
    inputs = {"scenario": scene, "method": method, "seed": seed, "model": None,
              "reality": "default", "retrain_seconds": RetrainSettings().max_seconds}  # fmt: skip
    d = mission_task(inputs, None)
    return (
        scene,
        method,
        seed,
        str(d["outcome"]),
        int(d["physical_collisions"]),
        len(d["retrainings"]),
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="test-dynamic")
    ap.add_argument("--seeds", type=int, nargs=2, default=(0, 19), metavar=("FIRST", "LAST"))
    ap.add_argument("--methods", default="td3dt,hitl")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    methods = args.methods.split(",")
    jobs = [(args.scene, m, s) for m in methods for s in range(*args.seeds)]
    with ProcessPoolExecutor(args.workers, initializer=_init) as pool:
        rows = list(pool.map(_mission, jobs))
    for scene, method, seed, outcome, collisions, retrainings in rows:
        print(f"{scene} {method} seed {seed}: {outcome}, {retrainings} retrainings, "
              f"{collisions} collisions")  # fmt: skip
    for m in methods:
        mine = [r for r in rows if r[1] == m]
        ok = sum(r[3] == "success" for r in mine)
        hits, retrained = sum(r[4] for r in mine), sum(r[5] for r in mine)
        print(f"{m}: success {ok} of {len(mine)}, collisions {hits}, retrainings {retrained}")


if __name__ == "__main__":
    main()
