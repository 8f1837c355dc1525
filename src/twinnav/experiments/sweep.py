"""``twinnav sweep SWEEP.yaml``: train a grid (seeds x TD3Config overrides) and evaluate each run.

Each run is one task of the execution layer (a local pool or Ray): it trains into
``OUT/runs/KEY/train`` (checkpoints, metrics.csv, policy.safetensors), evaluates the policy on the
sweep's test scenarios and writes ``eval.json``; the driver writes ``run.json`` once the run is
back. A run with ``run.json`` is never trained again; one without it but with a checkpoint (an
interrupted sweep, a killed worker) resumes from that checkpoint. ``OUT/summary.{csv,json,md}``
hold one row per run and one per configuration (mean over seeds, 95 % t interval);
``OUT/sweep.png`` plots them when matplotlib (the ``plot`` extra) is installed.

SWEEP.yaml::

    name: lr-and-batch          # optional
    seeds: 3                    # or a list: [0, 1, 2]
    recipe: paper               # paper (Table I) or shipped: the base of every run
    config: {hidden: [64, 64]}  # TD3Config fields for every run
    grid:                       # TD3Config fields: the product of these lists
      actor_lr: [1.0e-3, 3.0e-4]
    train: {episodes: 300, envs: 4, max_minutes: 10}   # TrainSettings fields
    eval: {scenarios: [test-static, test-close], episodes: 10, seed: 0}
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import io
import itertools
import json
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

from twinnav.agent.checkpoint import save_policy
from twinnav.agent.config import ConfigError, TD3Config
from twinnav.agent.recipe import SHIPPED_SETTINGS, shipped_td3_config
from twinnav.agent.train import Trainer, TrainSettings
from twinnav.errors import ScenarioError, SourcedError
from twinnav.experiments.evaluate import run_episodes, summarize
from twinnav.experiments.execution import (
    Task,
    make_backend,
    raise_failures,
    run_tasks,
    worker_cache,
)
from twinnav.experiments.missions import load_pretrained
from twinnav.experiments.stats import mean_ci
from twinnav.io import atomic_write, write_json, write_text
from twinnav.sim.worlds import load_scenario
from twinnav.yamlfiles import parse_yaml

TASK = "twinnav.experiments.sweep:train_run_task"
_TOP = {"name", "seeds", "recipe", "config", "grid", "train", "eval"}
_EVAL = {"scenarios": list, "episodes": int, "seed": int}


class SweepError(SourcedError, ValueError):
    """A sweep file that cannot be used: names the file, the key and the problem."""


@dataclass
class Sweep:
    """A validated sweep file."""

    source: str
    name: str = "sweep"
    seeds: list[int] = field(default_factory=lambda: [0])
    recipe: str = "paper"
    config: dict = field(default_factory=dict)
    grid: dict = field(default_factory=dict)
    train: dict = field(default_factory=dict)
    eval: dict = field(default_factory=dict)

    def runs(self) -> list[dict]:
        """Every run of the grid: its key, seed and TD3Config overrides."""
        names = list(self.grid)
        combos = list(itertools.product(*(self.grid[n] for n in names))) or [()]
        out = []
        for values in combos:
            overrides = dict(zip(names, values, strict=True))
            label = ",".join(f"{k}={_fmt(v)}" for k, v in overrides.items()) or "base"
            for s in self.seeds:
                key = f"{label}/seed{s}"
                out.append({"key": key, "label": label, "seed": s, "overrides": overrides})
        return out


def _fmt(v) -> str:
    return "x".join(map(str, v)) if isinstance(v, list | tuple) else str(v)


def load_sweep(path: str | Path) -> Sweep:
    """Read and validate SWEEP.yaml; the first problem raises a one-line :class:`SweepError`."""
    src = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SweepError(src, "", "file not found") from None
    except (OSError, UnicodeDecodeError) as e:
        raise SweepError(src, "", f"cannot read: {e}") from None
    doc = parse_yaml(text, src, SweepError)
    if not isinstance(doc, dict):
        raise SweepError(
            src, "", "expected a mapping of name, seeds, recipe, config, grid, train, eval"
        )
    for k in doc:
        if k not in _TOP:
            raise SweepError(src, str(k), f"unknown key (known: {', '.join(sorted(_TOP))})")
    sw = Sweep(src, name=str(doc.get("name", Path(src).stem)))
    sw.seeds = _seeds(src, doc.get("seeds", 1))
    sw.recipe = doc.get("recipe", "paper")
    if sw.recipe not in ("paper", "shipped"):
        raise SweepError(src, "recipe", f"must be paper or shipped, got {sw.recipe!r}")
    sw.config = _mapping(src, "config", doc.get("config", {}))
    sw.grid = _mapping(src, "grid", doc.get("grid", {}))
    for k, v in sw.grid.items():
        if not isinstance(v, list) or not v:
            raise SweepError(src, f"grid.{k}", "expected a non-empty list of values")
        if k == "seed" or k in sw.config:
            raise SweepError(src, f"grid.{k}", "set by seeds or config already; drop one")
    sw.train = _train(src, _mapping(src, "train", doc.get("train", {})))
    sw.eval = _eval(src, _mapping(src, "eval", doc.get("eval", {})))
    for run in sw.runs():  # every combination must make a valid TD3Config
        _td3_config(sw, run, src)
    return sw


def _seeds(src, v) -> list[int]:
    if isinstance(v, int) and not isinstance(v, bool):
        if v < 1:
            raise SweepError(src, "seeds", f"must be >= 1, got {v}")
        return list(range(v))
    if (
        isinstance(v, list)
        and v
        and all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in v)
    ):
        if len(set(v)) != len(v):
            raise SweepError(src, "seeds", "seeds repeat")
        return v
    raise SweepError(src, "seeds", f"expected a count or a list of seeds >= 0, got {v!r}")


def _mapping(src, key, v) -> dict:
    if not isinstance(v, dict):
        raise SweepError(src, key, f"expected a mapping, got {type(v).__name__}")
    return {str(k): x for k, x in v.items()}


def _train(src, train: dict) -> dict:
    fields = {f.name: f for f in dataclasses.fields(TrainSettings)}
    defaults = TrainSettings()
    for k, v in train.items():
        if k not in fields or k == "seed":
            known = ", ".join(sorted(set(fields) - {"seed"}))
            raise SweepError(src, f"train.{k}", f"unknown TrainSettings field (known: {known})")
        d = getattr(defaults, k)
        ok = (
            (isinstance(d, bool) and isinstance(v, bool))
            or (isinstance(d, int) and not isinstance(d, bool) and type(v) is int)
            or (isinstance(d, float) and type(v) in (int, float))
            or (isinstance(d, str) and isinstance(v, str))
            or (isinstance(d, tuple) and isinstance(v, list))
            or (isinstance(d, dict) and isinstance(v, dict))
            or (d is None and (v is None or type(v) in (int, float)))
        )
        if not ok:
            raise SweepError(src, f"train.{k}", f"expected a {type(d).__name__}, got {v!r}")
        if type(v) in (int, float) and v < 0:
            raise SweepError(src, f"train.{k}", f"must be >= 0, got {v}")
    for k in ("episodes", "envs"):
        if k in train and train[k] < 1:
            raise SweepError(src, f"train.{k}", f"must be >= 1, got {train[k]}")
    for k in ("scenario",):
        if k in train:
            _scenario(src, f"train.{k}", train[k])
    return train


def _eval(src, ev: dict) -> dict:
    for k, v in ev.items():
        if k not in _EVAL:
            raise SweepError(src, f"eval.{k}", f"unknown key (known: {', '.join(_EVAL)})")
        if not isinstance(v, _EVAL[k]) or isinstance(v, bool):
            raise SweepError(src, f"eval.{k}", f"expected a {_EVAL[k].__name__}, got {v!r}")
    out = {"scenarios": ["test-static", "test-close"], "episodes": 10, "seed": 0, **ev}
    if out["episodes"] < 1:
        raise SweepError(src, "eval.episodes", f"must be >= 1, got {out['episodes']}")
    if not out["scenarios"]:
        raise SweepError(src, "eval.scenarios", "expected at least one scenario")
    for i, sc in enumerate(out["scenarios"]):
        _scenario(src, f"eval.scenarios[{i}]", sc)
    return out


def _scenario(src, key, name) -> None:
    if not isinstance(name, str):
        raise SweepError(src, key, f"expected a scenario name or path, got {name!r}")
    try:
        load_scenario(name)
    except ScenarioError as e:
        raise SweepError(src, key, str(e)) from None


def _td3_config(sw: Sweep, run: dict, src: str = "sweep"):
    if sw.recipe == "shipped":
        base = shipped_td3_config().to_dict()
    else:
        base = TD3Config().to_dict()
    try:
        return TD3Config.from_dict({**base, **sw.config, **run["overrides"], "seed": run["seed"]})
    except ConfigError as e:
        raise SweepError(src, f"run {run['key']}", str(e)) from None


def _train_settings(sw_recipe: str, train: dict, seed: int):
    base = SHIPPED_SETTINGS if sw_recipe == "shipped" else TrainSettings()
    t = dict(train)
    if "eval_scenarios" in t:
        t["eval_scenarios"] = tuple(t["eval_scenarios"])
    return dataclasses.replace(base, **t, seed=seed)


# -- the task (runs on a worker) ---------------------------------------------------------------


def train_run_task(inputs: dict, workdir: Path) -> dict:
    """Train one run into ``workdir/train`` (resuming a checkpoint there), save its policy,
    evaluate it on the sweep's scenarios into ``workdir/eval.json``; returns the numbers."""
    run_dir = workdir / "train"
    resumed = (run_dir / "latest").exists()
    cfg = TD3Config.from_dict(inputs["config"])
    settings = _train_settings(inputs["recipe"], inputs["train"], inputs["seed"])
    t0 = time.perf_counter()
    with open(workdir / "train.log", "a") as logf, contextlib.redirect_stderr(logf):
        trainer = Trainer(run_dir, settings, cfg, resume=resumed, log=lambda m: print(m, file=logf))
        result = trainer.run()
    save_policy(run_dir / "policy.safetensors", trainer.agent, cfg, {"train": result})
    ev = inputs["eval"]
    res = summarize(
        run_episodes(trainer.agent.act, ev["scenarios"], ev["episodes"], ev["seed"], trainer.nav)
    )
    write_json(workdir / "eval.json", res)
    _keep_latest_checkpoint(run_dir)
    return {
        "train": result,
        "eval": res,
        "resumed": resumed,
        "task_wall_s": time.perf_counter() - t0,
    }


def _keep_latest_checkpoint(run_dir: Path) -> None:
    """Drop all checkpoints but the one ``latest`` names: the run folder travels back whole."""
    latest = (run_dir / "latest").read_text().strip()
    for d in run_dir.glob("ckpt-*"):
        if d.is_dir() and d.name != latest:
            shutil.rmtree(d)


def eval_task(inputs: dict, workdir: Path) -> dict:
    """An evaluation episode batch as a task: ``model`` (a policy file or run folder, or None for
    the shipped one) on ``scenarios`` x ``episodes`` from ``seed``; the summary of the batch."""
    pre = worker_cache(
        ("pretrained", inputs.get("model")), lambda: load_pretrained(inputs.get("model"))
    )
    eps = run_episodes(
        pre.agent.act, inputs["scenarios"], inputs["episodes"], inputs["seed"], pre.nav
    )
    return summarize(eps)


# -- the driver --------------------------------------------------------------------------------


def run_sweep(path, out, backend=None, max_retries: int = 2, log=print) -> dict:
    """Run every unfinished run of the sweep; write the summary (also on Ctrl-C, then re-raise)."""
    sw = load_sweep(path)
    out = Path(out)
    runs = sw.runs()
    tasks = []
    for r in runs:
        d = out / "runs" / r["key"]
        if (d / "run.json").is_file():
            continue
        inputs = {
            "recipe": sw.recipe,
            "seed": r["seed"],
            "config": _td3_config(sw, r, sw.source).to_dict(),
            "train": sw.train,
            "eval": sw.eval,
        }
        tasks.append(Task(r["key"], TASK, inputs, d))
    backend = backend or make_backend()
    log(
        f"sweep {sw.name}: {len(runs)} runs, {len(runs) - len(tasks)} done, {len(tasks)} to run "
        f"on {backend.describe()}"
    )
    by_key = {r["key"]: r for r in runs}

    def done(o) -> None:
        if o.status != "ok":
            log(f"{o.key}: {o.status}: {o.message}")
            return
        r = by_key[o.key]
        rec = {**r, **o.result, **o.record()}
        write_json(out / "runs" / o.key / "run.json", rec)
        log(
            f"{o.key}: success {o.result['eval']['success_rate']:.0%} "
            f"({o.worker.get('host')}:{o.worker.get('pid')}, attempt {o.attempts})"
        )

    outcomes = []
    try:
        outcomes = run_tasks(tasks, backend, max_retries=max_retries, on_done=done, log=log)
    finally:
        summary = write_summary(sw, out, runs, outcomes)
    log(f"wrote {out / 'summary.md'}")
    raise_failures(outcomes)
    return summary


def write_summary(sw: Sweep, out: Path, runs: list[dict], outcomes) -> dict:
    """summary.csv/json/md (and sweep.png) from every finished run's run.json."""
    failed = {o.key: o.record() for o in outcomes if o.status not in ("ok",)}
    rows = []
    for r in runs:
        p = out / "runs" / r["key"] / "run.json"
        if p.is_file():
            rec = json.loads(p.read_text())
            e, t = rec["eval"], rec["train"]
            rows.append(
                {
                    "key": r["key"],
                    "label": r["label"],
                    "seed": r["seed"],
                    "status": "ok",
                    "success_rate": e["success_rate"],
                    "collision_rate": e["collision_rate"],
                    "timeout_rate": e["timeout_rate"],
                    "travel_time_s": e["mean_travel_time_s"],
                    "episodes": t["episodes"],
                    "env_steps": t["env_steps"],
                    "train_wall_s": t["wall_s"],
                    "resumed": rec.get("resumed", False),
                    "attempts": rec.get("attempts", 1),
                    "retries": "; ".join(rec.get("retries", [])),
                    "worker": f"{rec['worker'].get('host')}:{rec['worker'].get('pid')}",
                    "node_id": rec["worker"].get("node_id", ""),
                }
            )
        else:
            f = failed.get(r["key"], {})
            rows.append(
                {
                    "key": r["key"],
                    "label": r["label"],
                    "seed": r["seed"],
                    "status": f.get("status", "not run"),
                    "retries": "; ".join(f.get("retries", [])),
                }
            )
    configs = []
    for label in dict.fromkeys(r["label"] for r in runs):
        ok = [x for x in rows if x["label"] == label and x["status"] == "ok"]
        ci = mean_ci([x["success_rate"] for x in ok])
        configs.append(
            {
                "label": label,
                "runs": len(ok),
                "success_mean": ci[0] if ci else None,
                "success_ci": [ci[1], ci[2]] if ci else None,
            }
        )
    summary = {"name": sw.name, "source": sw.source, "runs": rows, "configs": configs}
    write_json(out / "summary.json", summary)
    buf = io.StringIO()
    cols = list(dict.fromkeys(k for x in rows for k in x))
    w = csv.DictWriter(buf, cols)
    w.writeheader()
    w.writerows(rows)
    write_text(out / "summary.csv", buf.getvalue())
    plot = _plot(out, configs, rows)
    write_text(out / "summary.md", _markdown(summary, plot))
    return summary


def _markdown(summary: dict, plot: str | None) -> str:
    pct = lambda x: "-" if x is None else f"{100 * x:.0f} %"  # noqa: E731
    L = [
        f"# Sweep `{summary['name']}`",
        "",
        f"From `{summary['source']}`.",
        "",
        "| configuration | runs | success (mean over seeds) | 95 % interval |",
        "|---|---|---|---|",
    ]
    for c in summary["configs"]:
        ci = c["success_ci"]
        L.append(
            f"| `{c['label']}` | {c['runs']} | {pct(c['success_mean'])} | "
            + (f"[{pct(ci[0])}, {pct(ci[1])}]" if ci else "-")
            + " |"
        )
    L += [
        "",
        "| run | status | success | collision | episodes | train min | worker | retries |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for x in summary["runs"]:
        mins = f"{x['train_wall_s'] / 60:.1f}" if "train_wall_s" in x else "-"
        L.append(
            f"| `{x['key']}` | {x['status']} | {pct(x.get('success_rate'))} | "
            f"{pct(x.get('collision_rate'))} | {x.get('episodes', '-')} | {mins} | "
            f"{x.get('worker', '-')} | {x.get('retries') or '-'} |"
        )
    if plot:
        L += ["", f"![success per configuration]({plot})"]
    return "\n".join(L) + "\n"


def _plot(out: Path, configs: list[dict], rows: list[dict]) -> str | None:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None

    fig, ax = plt.subplots(figsize=(max(4, 1.2 * len(configs) + 2), 3.5), dpi=100)
    for i, c in enumerate(configs):
        ys = [x["success_rate"] for x in rows if x["label"] == c["label"] and x["status"] == "ok"]
        ax.scatter([i] * len(ys), ys, color="#9bb7e0", zorder=2)
        if c["success_mean"] is not None:
            lo, hi = c["success_ci"]
            m = c["success_mean"]
            ax.errorbar([i], [m], yerr=[[m - lo], [hi - m]], fmt="o", color="#1f4e9c", capsize=4)
    ax.set_xticks(range(len(configs)), [c["label"] for c in configs], rotation=20, ha="right")
    ax.set(ylabel="success rate", ylim=(-0.05, 1.05), title="Sweep: success per configuration")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    with atomic_write(out / "sweep.png") as f:
        fig.savefig(f, format="png")
    plt.close(fig)
    return "sweep.png"


def main(args) -> int:
    backend = make_backend(getattr(args, "workers", None), getattr(args, "ray", None))
    run_sweep(args.sweep, args.out, backend, max_retries=args.max_retries)
    return 0
