"""``twinnav reproduce``: the paper's comparison (Table III and its figures) on this machine.

TD3 (the pre-trained policy drives the robot on its raw scans), TD3DT (the twin with retraining)
and the human-assisted twin (the scripted operator) run missions on the test scenarios under a
reality profile over several seeds, as tasks of the execution layer (one
worker process per core, or a Ray cluster with ``--ray``). ``DIR/README.md`` gets the table
with 95 % intervals (Wilson for rates, t for times) beside the paper's published numbers, the
mission-level figures, and PNG figures; ``DIR/results.json`` every number.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np

from twinnav.agent.config import TD3Config
from twinnav.agent.recipe import SHIPPED_SETTINGS, shipped_td3_config
from twinnav.agent.train import Trainer
from twinnav.experiments.execution import (
    Task,
    make_backend,
    raise_failures,
    retry_report,
    run_tasks,
    worker_cache,
)
from twinnav.experiments.figures import paper_figures
from twinnav.experiments.missions import (
    COLLISION,
    SUCCESS,
    load_pretrained,
    rehearsal_buffers,
    run_mission,
)
from twinnav.experiments.planner_report import comparison_section, family_of, reproduce_methods
from twinnav.experiments.planner_report import suite_scenarios as _suite
from twinnav.experiments.stats import mean_ci, wilson
from twinnav.human.operators import make_operator
from twinnav.io import write_json, write_text
from twinnav.outputs import check_report_folder
from twinnav.robots.reality import load_profile
from twinnav.sim.scenario import Scenario, scenario_name
from twinnav.sim.worlds import load_scenario
from twinnav.twin.navigation import split_method
from twinnav.twin.retrain import RetrainSettings
from twinnav.twin.runtime import TwinSettings

METHODS = ("td3", "td3dt", "hitl")
LABELS = {"td3": "TD3", "td3dt": "TD3DT", "hitl": "Proposed (human-assisted twin)"}
SCENARIOS = ("test-static", "test-close", "test-dense", "test-dynamic", "test-u-trap", "test-gap")
# The paper's Table III (its real-robot and simulation comparison), in percent and seconds.
PAPER = {
    "hitl": {"success": 85, "collision": 10, "timeout": 5, "travel_s": 10},
    "td3": {"success": 65, "collision": 25, "timeout": 10, "travel_s": 17},
    "td3dt": {"success": 70, "collision": 20, "timeout": 10, "travel_s": 14},
}
REPORT_FILES = ("README.md", "results.json")  # what a reproduce folder holds


def mission_task(inputs: dict, workdir) -> dict:
    """One mission as an execution-layer task (pool or Ray): the pre-trained model is loaded
    once per worker process; returns the mission report with its trajectory."""
    scenario, method, seed = inputs["scenario"], inputs["method"], inputs["seed"]
    pre = worker_cache(("pretrained", inputs["model"]), lambda: load_pretrained(inputs["model"]))
    buffers = None
    base = split_method(method)[0]  # "hitl+astar": the assisted twin with the planner
    if base != "td3":
        buffers = pre.buffers or rehearsal_buffers(pre.agent, pre.nav, seed=seed)
    st = TwinSettings(retrain=RetrainSettings(max_seconds=inputs["retrain_seconds"]))
    human = make_operator(base, "scripted", scenario, seed)
    rep = run_mission(
        scenario,
        method,
        pre,
        reality=inputs["reality"],
        seed=seed,
        human=human,
        settings=st,
        buffers=buffers,
    )
    d = rep.to_dict()
    d["trajectory"] = [list(p) for p in rep.trajectory]
    return d


def run(
    out: str | Path,
    quick: bool = False,
    seeds: int | None = None,
    model=None,
    reality: str = "default",
    workers: int | None = None,
    retrain_seconds: float | None = None,
    scenarios=SCENARIOS,
    log=print,
    force: bool = False,
    planner: str = "none",
    suite: str | None = None,
    worlds: int = 2,
    backend=None,
) -> dict:
    """All missions into ``out``; a folder that holds a report already needs ``force``. With
    ``planner`` "astar" the twins with the planner run beside the paper's methods; ``suite``
    (a family or ``all``) replaces the scenes by ``worlds`` suite worlds per family."""
    if suite is not None:
        scenarios = _suite(suite, worlds)
    methods = reproduce_methods(planner)
    out = check_inputs(out, model, reality, scenarios, force)
    out.mkdir(parents=True, exist_ok=True)
    seeds = seeds or (1 if quick else 3)
    # the budget counts updates (the same on any machine); this is only the wall-clock cap
    retrain_seconds = retrain_seconds or RetrainSettings().max_seconds
    backend = backend or make_backend(workers)
    model = str(model) if model else None
    tasks = [
        Task(
            f"{scenario_name(sc)}/{m}/{s}",
            "twinnav.experiments.reproduce:mission_task",
            {
                "scenario": sc,
                "method": m,
                "seed": s,
                "reality": reality,
                "model": model,
                "retrain_seconds": retrain_seconds,
            },
        )  # fmt: skip
        for s in range(seeds)
        for sc in scenarios
        for m in methods
    ]
    log(
        f"{len(tasks)} missions ({len(scenarios)} scenarios x {len(methods)} methods x {seeds} "
        f"seeds) on {backend.describe()}"
    )
    t0 = time.perf_counter()

    def done(o):
        if o.status == "ok":
            d = o.result
            log(
                f"[{time.perf_counter() - t0:6.0f} s] {d['scenario']:13s} {d['method']:11s} "
                f"seed {d['seed']}: {d['outcome']} ({o.worker.get('host')}:{o.worker.get('pid')})"
            )

    outcomes = run_tasks(tasks, backend, on_done=done, log=log)
    raise_failures(outcomes)
    missions = [{**o.result, "worker": o.worker, "attempts": o.attempts} for o in outcomes]
    results = {
        "quick": quick,
        "seeds": seeds,
        "reality": reality,
        "scenarios": [scenario_name(sc) for sc in scenarios],
        "suite": suite,
        "wall_s": time.perf_counter() - t0,
        "methods": {},
        "paper": PAPER,
        "backend": backend.describe(),
        "retried": retry_report(outcomes),
    }
    for m in methods:
        results["methods"][m] = _method_stats([d for d in missions if d["method"] == m])
    results["missions"] = missions
    shown = (
        scenarios
        if suite is None
        else list({family_of(sc.name): sc for sc in reversed(scenarios)}.values())
    )
    # the suite: one world of each family
    figures = paper_figures(out, missions, shown, model, METHODS, LABELS)
    results["figures"] = figures
    write_json(out / "results.json", results)
    section = comparison_section(missions, methods, "family" if suite else "scenario")
    write_text(out / "README.md", _readme(results, figures) + "\n" + section)
    for line in results["retried"]:
        log(f"retried: {line}")
    log(f"wrote {out / 'README.md'} and {out / 'results.json'} in {results['wall_s']:.0f} s")
    return results


def check_inputs(out, model, reality, scenarios, force: bool) -> Path:
    """Everything a worker would fail on, checked here first: one line, not a broken pool."""
    out = check_report_folder(out, REPORT_FILES, force)
    load_profile(reality)
    for sc in scenarios:
        if not isinstance(sc, Scenario):
            load_scenario(sc)
    load_pretrained(model)
    return out


def _method_stats(ms: list[dict]) -> dict:
    n = len(ms)
    success = sum(d["outcome"] == SUCCESS for d in ms)
    collision = sum(d["outcome"] == COLLISION for d in ms)
    count = {"success": success, "collision": collision, "timeout": n - success - collision}
    out = {"missions": n}
    for k, c in count.items():
        lo, hi = wilson(c, n)
        out[f"{k}_rate"] = c / n if n else 0.0
        out[f"{k}_ci"] = [lo, hi]
    for key, field in (("travel_time_s", "travel_time_s"), ("mission_time_s", "mission_time_s"),
                       ("waiting_time_s", "waiting_time_s")):  # fmt: skip
        ci = mean_ci([d[field] for d in ms if d["outcome"] == SUCCESS])
        out[key] = ci[0] if ci else None
        out[f"{key}_ci"] = [max(0.0, ci[1]), ci[2]] if ci else None  # a time is never negative
    retr = [r for d in ms for r in d["retrainings"]]
    out["retrainings"] = len(retr)
    ci = mean_ci([r["seconds"] for r in retr])
    out["retrain_time_s"] = ci[0] if ci else None
    out["retrain_time_ci"] = [ci[1], ci[2]] if ci else None
    out["human_steps"] = sum(d["human_steps"] for d in ms)
    learned = [r["human_steps"] for r in retr if r["episodes"] > 0]
    out["median_human_steps"] = float(np.median(learned)) if learned else None
    out["waits"] = sum(d.get("waits", 0) for d in ms)
    out["waits_resolved"] = sum(d.get("waits_resolved", 0) for d in ms)  # retrainings avoided
    out["retrainings_wall_capped"] = sum(bool(r.get("wall_capped")) for r in retr)
    out["physical_collisions"] = sum(d["physical_collisions"] for d in ms)
    out["per_scenario"] = {
        sc: {
            "missions": len(g := [d for d in ms if d["scenario"] == sc]),
            "success_rate": sum(d["outcome"] == SUCCESS for d in g) / len(g),
        }
        for sc in dict.fromkeys(d["scenario"] for d in ms)
    }
    return out


def _pct(x):
    return "-" if x is None else f"{100 * x:.0f} %"


def _readme(res: dict, figures: dict) -> str:
    L = [
        "# twinnav: reproduction of the paper's comparison",
        "",
        f"Reality profile `{res['reality']}`, {res['seeds']} seed(s), scenarios "
        + ", ".join(f"`{s}`" for s in res["scenarios"])
        + f"; {sum(v['missions'] for v in res['methods'].values())} missions in "
        f"{res['wall_s'] / 60:.1f} min{' (--quick)' if res['quick'] else ''}.",
        "",
        "## Table III: ours (95 % interval) beside the paper's",
        "",
        "| metric | " + " | ".join(LABELS[m] for m in METHODS) + " |",
        "|---|" + "---|" * len(METHODS),
    ]
    for k, name in (
        ("success", "Success rate"),
        ("collision", "Collision rate"),
        ("timeout", "Timeout rate"),
    ):
        cells = []
        for m in METHODS:
            r = res["methods"][m]
            lo, hi = r[f"{k}_ci"]
            cells.append(f"{_pct(r[f'{k}_rate'])} [{_pct(lo)}, {_pct(hi)}] (paper {PAPER[m][k]} %)")
        L.append(f"| {name} | " + " | ".join(cells) + " |")
    cells = []
    for m in METHODS:
        r = res["methods"][m]
        t, ci = r["travel_time_s"], r["travel_time_s_ci"]
        txt = "-" if t is None else f"{t:.1f} s [{ci[0]:.1f}, {ci[1]:.1f}]"
        cells.append(f"{txt} (paper {PAPER[m]['travel_s']} s)")
    L.append("| Average travel time | " + " | ".join(cells) + " |")
    L += [
        "",
        "Travel time: successful missions, physical control steps x 0.1 s. The paper's "
        "numbers come from its own Gazebo and Husky runs, not from these worlds.",
        "",
        "## Mission time, retraining, human steps",
        "",
        "| | " + " | ".join(LABELS[m] for m in METHODS) + " |",
        "|---|" + "---|" * 3,
    ]
    rows = [
        ("Mission time (travel + waiting + halted)", "mission_time_s", "s"),
        ("Waiting for movers", "waiting_time_s", "s"),
        ("Retraining time per retraining", "retrain_time_s", "s"),
    ]
    for name, key, unit in rows:
        cells = []
        for m in METHODS:
            v = res["methods"][m][key]
            cells.append("-" if v is None else f"{v:.1f} {unit}")
        L.append(f"| {name} | " + " | ".join(cells) + " |")
    for name, key in (
        ("Retrainings", "retrainings"),
        ("Human steps", "human_steps"),
        ("Waits for movers (resolved without retraining)", "waits_resolved"),
        ("Physical collisions", "physical_collisions"),
    ):
        L.append(f"| {name} | " + " | ".join(str(res["methods"][m][key]) for m in METHODS) + " |")
    L += [
        "",
        "## Success per scenario",
        "",
        "| scenario | " + " | ".join(LABELS[m] for m in METHODS) + " |",
        "|---|" + "---|" * 3,
    ]
    for sc in res["scenarios"]:
        L.append(
            f"| `{sc}` | "
            + " | ".join(
                _pct(res["methods"][m]["per_scenario"].get(sc, {}).get("success_rate"))
                for m in METHODS
            )
            + " |"
        )
    L += ["", "## Figures", ""]
    for title, f in figures.items():
        L += [f"### {title}", "", f"![{title}]({f})", ""]
    return "\n".join(L) + "\n"


def main(args) -> int:
    model = args.model
    force = getattr(args, "force", False)
    if args.train:
        check_report_folder(args.out, REPORT_FILES, force)  # before the pre-training, not after
        run_dir = Path(args.out) / "pretraining"
        settings = dataclasses.replace(SHIPPED_SETTINGS, max_minutes=3.0 if args.quick else 20.0)
        cfg: TD3Config = shipped_td3_config()
        print(f"pre-training for up to {settings.max_minutes:g} min into {run_dir}")
        Trainer(run_dir, settings, cfg).run()
        model = str(run_dir)
    backend = make_backend(getattr(args, "workers", None), getattr(args, "ray", None))
    run(
        args.out,
        quick=args.quick,
        seeds=args.seeds,
        model=model,
        reality=args.reality,
        force=force,
        planner=getattr(args, "planner", "astar"),
        suite=getattr(args, "suite", None),
        worlds=getattr(args, "worlds", None) or 2,
        backend=backend,
    )
    return 0
