"""The execution layer on its two backends: a local process pool and a real two-node local Ray
(a head and a second node on this machine, 1 CPU each); no mocks."""

import csv
import json
import os
import subprocess
import sys
import threading
import time

import pytest

from twinnav.errors import UserError
from twinnav.experiments.execution import (
    PoolBackend,
    Task,
    raise_failures,
    retry_report,
    run_tasks,
)

PROBE = "twinnav.experiments.execution:probe"
TINY = """
seeds: 1
config: {hidden: [16, 16], replay_size: 2000, priority_size: 2000}
train: {episodes: 2, envs: 2, learning_starts: 20, eval_every: 0, nav: {max_steps: 20}}
eval: {scenarios: [test-static], episodes: 1}
"""
LONGER = """
seeds: 1
config: {hidden: [16, 16], replay_size: 2000, priority_size: 2000}
train: {episodes: 10, envs: 1, learning_starts: 20, eval_every: 0, checkpoint_every: 2,
        nav: {max_steps: 20}}
eval: {scenarios: [test-static], episodes: 1}
"""


def test_importing_the_layer_does_not_import_ray():
    code = "import sys, twinnav.experiments.execution; print('ray' in sys.modules)"
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True
    )
    assert out.stdout.strip() == "False"


def _batch(tmp_path, n=3):
    return [
        Task(f"t{i}", PROBE, {"value": i, "files": {"out.txt": f"task {i}"}}, tmp_path / f"t{i}")
        for i in range(n)
    ]


def test_pool_runs_tasks_in_order_and_writes_their_files(tmp_path):
    outs = run_tasks(_batch(tmp_path), PoolBackend(2))
    assert [o.status for o in outs] == ["ok"] * 3
    assert [o.result["value"] for o in outs] == [0, 1, 2]
    assert (tmp_path / "t2" / "out.txt").read_text() == "task 2"
    assert all(o.worker["pid"] != os.getpid() and o.worker["host"] for o in outs)


def test_pool_retries_a_killed_worker_and_reports_it(tmp_path):
    tasks = [Task("dies", PROBE, {"value": 7, "die_first": True}), Task("fine", PROBE, {})]
    outs = run_tasks(tasks, PoolBackend(1), max_retries=2)
    dies = outs[0]
    assert dies.status == "ok" and dies.result == {"value": 7, "attempt": 2}
    assert dies.attempts == 2 and "worker process died" in dies.retries[0]
    assert retry_report(outs)[0].startswith("dies: attempt 1")


def test_pool_retries_are_bounded(tmp_path):
    # dies on attempt 1 and max_retries=0: one attempt, then failed, no loop
    outs = run_tasks([Task("dies", PROBE, {"die_first": True})], PoolBackend(1), max_retries=0)
    assert outs[0].status == "failed" and outs[0].attempts == 1
    with pytest.raises(UserError, match="task dies"):
        raise_failures(outs)


def test_bad_input_fails_once_with_its_message():
    outs = run_tasks([Task("bad", PROBE, {"fail": "no such scenario 'x'"})], PoolBackend(1))
    assert outs[0].status == "error" and outs[0].attempts == 1
    with pytest.raises(UserError, match="probe: no such scenario 'x'"):
        raise_failures(outs)


def test_duplicate_keys_are_refused():
    with pytest.raises(UserError, match="unique"):
        run_tasks([Task("a", PROBE), Task("a", PROBE)], PoolBackend(1))


# -- a real local Ray: a head and a second node, 1 CPU each ------------------------------------


@pytest.fixture(scope="module")
def ray_cluster():
    ray = pytest.importorskip("ray", reason="Ray is not installed (the `ray` extra)")
    from ray.cluster_utils import Cluster

    mem = 80 * 2**20
    cluster = Cluster(
        initialize_head=True, head_node_args={"num_cpus": 1, "object_store_memory": mem}
    )
    cluster.add_node(num_cpus=1, object_store_memory=mem)
    ray.init(address=cluster.address)
    cluster.wait_for_nodes()
    from twinnav.experiments.execution import RayBackend

    backend = RayBackend(cluster.address)
    backend.cluster = cluster  # for the test that adds a node and kills it
    yield backend
    ray.shutdown()
    cluster.shutdown()


def test_ray_brings_files_back_and_names_the_nodes(ray_cluster, tmp_path):
    tasks = [
        Task(
            f"t{i}",
            PROBE,
            {"value": i, "sleep_s": 0.5, "files": {"o.txt": f"{i}"}},
            tmp_path / f"t{i}",
        )
        for i in range(4)
    ]
    outs = run_tasks(tasks, ray_cluster)
    assert [o.result["value"] for o in outs] == [0, 1, 2, 3]
    assert (tmp_path / "t3" / "o.txt").read_text() == "3"
    assert all(o.worker["node_id"] for o in outs)
    assert len({o.worker["node_id"] for o in outs}) == 2  # 4 half-second tasks on 2 one-CPU nodes


def test_ray_ships_an_earlier_folder_to_the_task(ray_cluster, tmp_path):
    dest = tmp_path / "run"
    dest.mkdir()
    (dest / "old.txt").write_text("from an earlier attempt")
    run_tasks([Task("r", PROBE, {"files": {"new.txt": "x"}}, dest)], ray_cluster)
    assert (dest / "old.txt").read_text() == "from an earlier attempt"
    assert (dest / "new.txt").read_text() == "x"


def test_ray_and_pool_give_the_same_seeded_results(ray_cluster):
    tasks = [
        Task(
            f"e{s}",
            "twinnav.experiments.sweep:eval_task",
            {
                "model": None,
                "scenarios": ["test-static", "test-close"],
                "episodes": 2,
                "seed": 10 * s,
            },
        )  # fmt: skip
        for s in range(2)
    ]
    pool = run_tasks(tasks, PoolBackend(2))
    ray = run_tasks(tasks, ray_cluster)
    assert [o.status for o in pool + ray] == ["ok"] * 4
    assert [o.result for o in pool] == [o.result for o in ray]


def test_ray_brings_a_training_run_folder_back(ray_cluster, tmp_path):
    from twinnav.experiments.sweep import run_sweep

    (tmp_path / "s.yaml").write_text(TINY)
    summary = run_sweep(tmp_path / "s.yaml", tmp_path / "out", ray_cluster, log=lambda m: None)
    row = summary["runs"][0]
    assert row["status"] == "ok" and row["node_id"]
    run = tmp_path / "out" / "runs" / row["key"]
    assert (run / "train" / "policy.safetensors").is_file() and (run / "train.log").is_file()


def test_ray_retries_a_killed_worker(ray_cluster):
    outs = run_tasks([Task("dies", PROBE, {"value": 1, "die_first": True})], ray_cluster)
    assert outs[0].status == "ok" and outs[0].result == {"value": 1, "attempt": 2}
    assert outs[0].attempts == 2 and "WorkerCrashedError" in outs[0].retries[0]


def test_a_node_that_dies_mid_task_has_its_task_rerun_on_another_node(ray_cluster, tmp_path):
    cluster = ray_cluster.cluster
    doomed = cluster.add_node(num_cpus=1, object_store_memory=80 * 2**20)
    cluster.wait_for_nodes()
    doomed_id = doomed.node_id
    tasks = [  # three 4 s tasks on three one-CPU nodes: one of them runs on the doomed node
        Task(f"n{i}", PROBE, {"value": i, "sleep_s": 4.0, "files": {"o.txt": f"{i}"}},
             tmp_path / f"n{i}")
        for i in range(3)
    ]  # fmt: skip
    killer = threading.Timer(2.0, lambda: cluster.remove_node(doomed, allow_graceful=False))
    killer.start()
    try:
        outs = run_tasks(tasks, ray_cluster, log=lambda m: None)
    finally:
        killer.join()
    assert [o.status for o in outs] == ["ok"] * 3
    assert [o.result["value"] for o in outs] == [0, 1, 2]
    assert all((tmp_path / f"n{i}" / "o.txt").read_text() == f"{i}" for i in range(3))
    rerun = [o for o in outs if o.attempts == 2]
    assert len(rerun) == 1, [(o.key, o.attempts, o.retries) for o in outs]
    assert any(n in rerun[0].retries[0] for n in ("NodeDiedError", "WorkerCrashedError"))
    nodes = {n["NodeID"] for n in ray_cluster.ray.nodes()}
    assert doomed_id in nodes and all(o.worker["node_id"] in nodes for o in outs)  # same ids
    assert all(o.worker["node_id"] != doomed_id for o in outs)  # every result from a live node


def test_ray_interrupt_cancels_its_running_tasks_and_keeps_what_finished(ray_cluster, tmp_path):
    tasks = [
        Task("quick", PROBE, {"files": {"done.txt": "kept"}}, tmp_path / "quick"),
        Task("slow", PROBE, {"sleep_s": 60, "files": {"x.txt": "x"}}, tmp_path / "slow"),
    ]
    seen = []

    def interrupt(o):  # Ctrl-C arrives once the quick task is back
        seen.append((o.key, o.status))
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_tasks(tasks, ray_cluster, on_done=interrupt)
    assert seen == [("quick", "ok")] and (tmp_path / "quick" / "done.txt").read_text() == "kept"
    assert not (tmp_path / "slow").exists()  # nothing of the cancelled task came back
    # its CPU is free again long before its 60 s sleep: the task was cancelled, not left running
    ray = ray_cluster.ray
    for _ in range(150):
        if ray.available_resources().get("CPU", 0) >= 2:
            break
        time.sleep(0.2)
    assert ray.available_resources().get("CPU", 0) == 2


def test_ray_eval_episodes_equal_the_in_process_ones(ray_cluster, tiny_model):
    from twinnav.experiments.eval_layer import layer_episodes
    from twinnav.experiments.evaluate import run_episodes
    from twinnav.experiments.missions import load_pretrained

    pre = load_pretrained(str(tiny_model))
    here = run_episodes(pre.agent.act, ["test-static", "test-close"], 2, 3, pre.nav)
    ray = layer_episodes(ray_cluster, str(tiny_model), ["test-static", "test-close"], 2, 3)
    rows = lambda eps: [(e.scenario, e.seed, e.outcome, e.steps) for e in eps]  # noqa: E731
    assert rows(ray) == rows(here)


def test_ray_bad_input_fails_once(ray_cluster):
    outs = run_tasks([Task("bad", PROBE, {"fail": "bad reality 'y'"})], ray_cluster)
    assert outs[0].status == "error" and outs[0].attempts == 1
    with pytest.raises(UserError, match="bad reality 'y'"):
        raise_failures(outs)


def test_an_interrupt_cancels_what_runs_and_keeps_what_finished(tmp_path):
    tasks = [
        Task("quick", PROBE, {"files": {"done.txt": "kept"}}, tmp_path / "quick"),
        Task("slow", PROBE, {"sleep_s": 60}, tmp_path / "slow"),
    ]
    backend = PoolBackend(2)
    seen = []

    def interrupt(o):  # Ctrl-C arrives once the quick task is back
        seen.append((o.key, o.status))
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_tasks(tasks, backend, on_done=interrupt)
    assert seen == [("quick", "ok")] and (tmp_path / "quick" / "done.txt").read_text() == "kept"
    assert backend.pool is None  # its processes were stopped, the slow task with them


def test_a_training_run_killed_mid_run_is_retried_once_and_resumes_from_its_checkpoint(tmp_path):
    from twinnav.experiments.sweep import run_sweep

    (tmp_path / "s.yaml").write_text(LONGER)
    run = tmp_path / "out" / "runs" / "base" / "seed0"
    backend, killed = PoolBackend(1), []

    def kill_once_checkpointed():  # SIGKILL the worker once its first checkpoint is on disk
        for _ in range(30000):
            if (run / "train" / "latest").exists() and backend.pool is not None:
                for p in list(backend.pool._processes.values()):
                    os.kill(p.pid, 9)
                    killed.append(p.pid)
                return
            time.sleep(0.005)

    killer = threading.Thread(target=kill_once_checkpointed, daemon=True)
    killer.start()
    summary = run_sweep(tmp_path / "s.yaml", tmp_path / "out", backend, max_retries=1,
                        log=lambda m: None)  # fmt: skip
    killer.join(timeout=5)
    assert killed and summary["runs"][0]["status"] == "ok"
    rec = json.loads((run / "run.json").read_text())
    assert rec["attempts"] == 2 and rec["resumed"] is True
    assert "worker process died" in rec["retries"][0]
    with open(run / "train" / "metrics.csv") as f:
        episodes = [int(row["episode"]) for row in csv.DictReader(f)]
    assert sorted(episodes) == episodes and len(set(episodes)) == len(episodes) == 10
    assert rec["train"]["episodes"] == 10
