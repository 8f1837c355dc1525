"""``twinnav bench retrain``: time from halt to resume, hitl (scripted operator) against td3dt.

A controlled comparison: both methods retrain from the *same* halts. For every scenario and
seed a twin mission runs under the ``default`` reality until its first halt that needs learning
(one the present policy cannot already solve from the twin's snapshot). That halt is captured
whole -- the twin's world, the agent (weights and optimizers) and its buffers -- and the mission
stops there. Then copies of it retrain as TD3DT (no human) and with the scripted operator
(hitl), ``repeats`` times each with retraining seeds 0, 1, ... (the same seeds and budget, in
updates, for both): whether a retraining validates after 100 or after 1,000 updates is much
a matter of its exploration noise, so one run per halt says little. Reported: every paired
halt-to-resume time (a retraining that runs out of budget counts the time it took to spend
it), the share of retrainings whose budget ran out, the human steps per retraining, the medians
of each method and their ratio (``speedup``), the same for the updates to resume (which do not
depend on the machine's load: ``speedup_updates``), the 90th percentiles, and how often each
validated. A halt at which the
twin's robot is deep inside the collision distance of a mirrored obstacle (more than the safety
check's ``escape_band``; a perception artefact: the physical robot has not collided) cannot be
retrained -- every episode would end at its first step -- and is listed apart
(``halt_inside_obstacle``), not timed.

It also reports how far the retrained policy's actions stay from the human's on the states the
human demonstrated (0 would be a copy: the paper's "does not overly focus on human-like
behaviour").

Scenarios: ``test-close`` (the paper's scene b) and the harder ``test-u-trap``, ``test-gap``,
``test-dense`` and ``test-slalom``.
"""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import torch

from twinnav.envs.core import NavCore
from twinnav.experiments.execution import (
    Task,
    make_backend,
    raise_failures,
    run_tasks,
    worker_cache,
)
from twinnav.experiments.missions import MissionHooks, load_pretrained, run_mission
from twinnav.human.operators import make_operator
from twinnav.io import write_json
from twinnav.outputs import check_output_file
from twinnav.sim.worlds import load_scenario
from twinnav.twin.course import CourseSettings
from twinnav.twin.retrain import Retrainer, RetrainSettings
from twinnav.twin.safety import SafetySettings, collision_threshold

SCENARIOS = ("test-close", "test-u-trap", "test-gap", "test-dense", "test-slalom")


class _Captured(BaseException):
    """Raised from inside the mission to stop it at the captured halt (a BaseException: the
    control loop turns any Exception into the outcome "error")."""


def capture_halt(scenario, pre, seed: int, reality: str = "default"):
    """The first halt of a td3dt mission that needs learning, or None if it has none.

    Returns a dict: ``snapshot`` (the twin's world), ``scenario``, ``nav``, ``time_s`` (mission
    time of the halt), ``reason``, ``clearance_m`` (the twin robot's clearance there),
    ``strict`` (a halt on no progress, whose retraining validates with the stall rule),
    ``steps_left`` (the mission's control steps left, within which validations must reach the
    goal) and ``state`` = (agent, sampler, replay, priority) as they were.
    """
    found: dict = {}

    def on_runtime(rt):
        original = rt.retrainer.run

        def run(source, human=None, on_status=None, abort=None, strict=False, steps_left=None):
            snap = source.snapshot(0)
            ok, _ = rt.retrainer.validate(source, snap, strict=strict, steps_left=steps_left)
            if ok:  # nothing to learn here: let the mission go on
                return original(source, human=human, on_status=on_status, abort=abort,
                                strict=strict, steps_left=steps_left)  # fmt: skip
            r = rt.retrainer
            found.update(
                snapshot=snap,
                strict=strict,  # a halt on no progress: validated with the stall rule
                steps_left=steps_left,  # the mission's control steps left: validations' limit
                scenario=source.scenarios[0],
                nav=source.config,
                time_s=rt.clock,
                reason=rt.modes.reason,
                clearance_m=float(source.clearance[0]),
                state=copy.deepcopy((r.agent, r.sampler, r.replay, r.priority)),
            )
            raise _Captured

        rt.retrainer.run = run
        return None

    try:
        hooks = MissionHooks(on_runtime=on_runtime)
        run_mission(scenario, "td3dt", pre, reality=reality, seed=seed, hooks=hooks)
    except _Captured:
        return found
    return None


def retrain_from(halt: dict, method: str, seed: int, settings=None):
    """Retrain a fresh copy of a captured halt as ``method`` (td3dt or hitl); the result."""
    agent, sampler, replay, priority = copy.deepcopy(halt["state"])
    source = NavCore(halt["scenario"], 1, halt["nav"])
    source.restore(0, halt["snapshot"])
    human = make_operator(method, "scripted", halt["scenario"], seed)
    # validation keeps the safety check's margin, as in a mission
    safety = SafetySettings()
    retrainer = Retrainer(
        agent, sampler, replay, priority, settings, seed, safety.margin, safety.escape_band,
        (safety.stall_s, safety.stall_m),
    )  # fmt: skip
    return retrainer.run(source, human=human, strict=halt.get("strict", False),
                         steps_left=halt.get("steps_left"))  # fmt: skip


def _warm_up(halt: dict) -> None:
    """One update on a throw-away copy: torch loads its optimizer code on the first step
    (about a second), which would otherwise be timed in whichever retraining runs first."""
    agent, sampler, _, _ = copy.deepcopy(halt["state"])
    agent.update(sampler.sample(agent.config.batch_size, np.random.default_rng(0)))


def halt_task(inputs: dict, workdir=None) -> dict:
    """One scenario and seed of the bench as an execution-layer task (pool or Ray): capture its
    halt and retrain it ``repeats`` times each way; JSON-able rows (see :func:`run`)."""
    pre = worker_cache(
        ("pretrained", inputs.get("model")), lambda: load_pretrained(inputs.get("model"))
    )
    settings = RetrainSettings(**inputs.get("settings", {}))
    if inputs.get("no_course"):
        settings.course = CourseSettings(enabled=False)
    return _halt_rows(
        inputs["scenario"], inputs["seed"], inputs["reality"], pre, inputs["repeats"], settings
    )


def _halt_rows(sc, seed: int, reality: str, pre, repeats: int, settings) -> dict:
    """Capture one halt and retrain it both ways: {"status", "rows", "gaps"}."""
    torch.set_num_threads(1)  # as in a mission: the control loop shares the machine
    halt = capture_halt(sc, pre, seed, reality)
    if halt is None:
        return {"status": "no halt", "rows": [], "gaps": []}
    limit = halt["nav"].collision_distance
    if collision_threshold(halt["clearance_m"], limit, SafetySettings().escape_band) is None:
        # nothing to learn from there (each episode would collide at once): counted apart
        return {"status": "inside", "rows": [], "gaps": []}
    _warm_up(halt)
    rows, gaps = [], []
    for rep in range(repeats):
        row = {"scenario": sc, "seed": seed, "halt_time_s": round(halt["time_s"], 2)}
        row["repeat"] = rep
        for method in ("td3dt", "hitl"):
            res = retrain_from(halt, method, rep, settings)
            row[method] = _record(res, res.seconds)  # a budget out took as long as it lasted
            if method == "hitl" and res.imitation_gap_after is not None:
                gaps.append((res.imitation_gap_before, res.imitation_gap_after))
        rows.append(row)
    return {"status": "ok", "rows": rows, "gaps": gaps}


def run(
    seeds: int = 3,
    scenarios=SCENARIOS,
    reality: str = "default",
    model=None,
    log=print,
    repeats: int = 3,
    settings=None,
    backend=None,
):
    """The bench; with an execution-layer ``backend`` (pool or Ray) each halt is one task
    (the retraining ``settings`` travel as their plain fields), else all run here in turn."""
    settings = settings or RetrainSettings()
    keys = [(sc, seed) for sc in scenarios for seed in range(seeds)]
    if backend is None:
        pre = load_pretrained(model)
        done = [_halt_rows(sc, seed, reality, pre, repeats, settings) for sc, seed in keys]
    else:
        tasks = [
            Task(
                f"{sc}/{seed}",
                "twinnav.experiments.bench_retrain:halt_task",
                {
                    "scenario": sc,
                    "seed": seed,
                    "reality": reality,
                    "repeats": repeats,
                    "model": str(model) if model else None,
                    "no_course": not settings.course.enabled,
                    "settings": _scalars(settings),
                },
            )  # fmt: skip
            for sc, seed in keys
        ]
        outcomes = run_tasks(tasks, backend, log=log)
        raise_failures(outcomes)
        done = [o.result for o in outcomes]
    pairs = [row for d in done for row in d["rows"]]
    gaps = [tuple(g) for d in done for g in d["gaps"]]
    no_halt = [
        f"{sc}/{seed}" for (sc, seed), d in zip(keys, done, strict=True) if d["status"] == "no halt"
    ]
    inside = [
        f"{sc}/{seed}" for (sc, seed), d in zip(keys, done, strict=True) if d["status"] == "inside"
    ]
    for row in pairs:
        log(
            f"{row['scenario']:12s} seed {row['seed']} halt at {row['halt_time_s']:5.1f} s, "
            f"repeat {row['repeat']}: "
            + " | ".join(
                f"{m} {row[m]['seconds']:5.1f} s "
                f"{'validated' if row[m]['validated'] else 'budget out'} "
                f"({row[m]['updates']} updates)"
                for m in ("td3dt", "hitl")
            )
        )
    times = {m: [r[m]["seconds"] for r in pairs] for m in ("td3dt", "hitl")}
    counts = {m: [r[m]["updates"] for r in pairs] for m in ("td3dt", "hitl")}
    validated = {m: [r[m]["validated"] for r in pairs] for m in ("td3dt", "hitl")}
    human_steps = [r["hitl"]["human_steps"] for r in pairs]
    med = {m: float(np.median(v)) if v else None for m, v in times.items()}
    p90 = {m: float(np.percentile(v, 90)) if v else None for m, v in times.items()}
    med_u = {m: float(np.median(v)) if v else None for m, v in counts.items()}
    out = {
        "scenarios": list(scenarios),
        "seeds": seeds,
        "repeats": repeats,
        "reality": reality,
        "hitl_median_s": med["hitl"],
        "td3dt_median_s": med["td3dt"],
        "speedup": (med["td3dt"] / med["hitl"]) if med["hitl"] and med["td3dt"] else None,
        "hitl_median_updates": med_u["hitl"],
        "td3dt_median_updates": med_u["td3dt"],
        "speedup_updates": (
            med_u["td3dt"] / med_u["hitl"] if med_u["hitl"] and med_u["td3dt"] else None
        ),
        "hitl_p90_s": p90["hitl"],
        "td3dt_p90_s": p90["td3dt"],
        "halts": len({(r["scenario"], r["seed"]) for r in pairs}),
        "retrainings": len(pairs),
        "no_learning_halt": no_halt,
        "halt_inside_obstacle": inside,
        "hitl_validated": sum(validated["hitl"]),
        "td3dt_validated": sum(validated["td3dt"]),
        "human_steps_per_retraining": human_steps,
        # assisted retrainings validated along the human's way (the robot drives it first)
        "hitl_along_human_way": sum(1 for r in pairs if r["hitl"].get("human_way_steps")),
        "median_human_steps": float(np.median(human_steps)) if human_steps else None,
        "budget_exhausted_share": {
            m: (1.0 - sum(v) / len(v)) if v else None for m, v in validated.items()
        },
        "course": settings.course.enabled,
        "imitation_gap_before_median": float(np.median([g[0] for g in gaps])) if gaps else None,
        "imitation_gap_after_median": float(np.median([g[1] for g in gaps])) if gaps else None,
        "pairs": pairs,
    }
    log(
        f"{out['halts']} halts x {repeats} retrainings each way: median halt-to-resume hitl "
        f"{_s(med['hitl'])}, td3dt {_s(med['td3dt'])}, speedup "
        + (f"{out['speedup']:.2f}x" if out["speedup"] else "n/a")
        + f" (updates: hitl {_n(med_u['hitl'])}, td3dt {_n(med_u['td3dt'])})"
        + f"; 90th percentile hitl {_s(p90['hitl'])}, td3dt {_s(p90['td3dt'])}"
        + f"; validated hitl {out['hitl_validated']}, td3dt {out['td3dt_validated']}"
        + f" of {len(pairs)}"
        + (f"; median human steps {out['median_human_steps']:.0f}" if human_steps else "")
        + f"; along the human's way {out['hitl_along_human_way']}"
    )
    if gaps:
        log(
            f"policy vs human on the demonstrated states: mean action distance "
            f"{out['imitation_gap_before_median']:.2f} before, "
            f"{out['imitation_gap_after_median']:.2f} after retraining (0 = a pure copy)"
        )
    return out


def _scalars(settings) -> dict:
    """The plain (JSON-able) fields of retraining settings, to rebuild them in a task."""
    return {
        f.name: getattr(settings, f.name)
        for f in dataclasses.fields(settings)
        if isinstance(getattr(settings, f.name), bool | int | float | str)
    }


def _record(res, took: float) -> dict:
    """One retraining of the bench as its JSON row."""
    return {
        "seconds": round(took, 2),
        "validated": res.success,
        "episodes": res.episodes,
        "updates": res.updates,
        "human_steps": res.human_steps,
        "course_changes": [c["stage"] for c in res.course_changes],
        "wall_capped": res.wall_capped,
        # validated along the human's way: its steps, which the robot drives first (0: none)
        "human_way_steps": res.human_way_steps,
    }


def _s(x):
    return "n/a" if x is None else f"{x:.1f} s"


def _n(x):
    return "n/a" if x is None else f"{x:.0f}"


def main(args) -> int:
    check_output_file(args.json, "--json")  # before the measurement, not after it
    names = getattr(args, "scenarios", None)
    scenarios = tuple(n.strip() for n in names.split(",") if n.strip()) if names else SCENARIOS
    for name in scenarios:
        load_scenario(name)  # a bad name: one line now, not after the first halts
    settings = RetrainSettings()
    if getattr(args, "no_course", False):
        settings.course = CourseSettings(enabled=False)
    seeds = getattr(args, "seeds", None) or (1 if args.quick else 3)
    repeats = getattr(args, "repeats", None) or (1 if args.quick else 3)
    workers, ray = getattr(args, "workers", None), getattr(args, "ray", None)
    backend = make_backend(workers, ray) if (workers and workers > 1) or ray else None
    out = run(seeds=seeds, repeats=repeats, scenarios=scenarios, settings=settings, backend=backend)
    if args.json:
        write_json(args.json, out)
    return 0
