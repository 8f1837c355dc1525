"""The planner's part of ``reproduce`` and ``eval``: which methods, which worlds, which tables.

The paper's methods (TD3, TD3DT, the assisted twin) run as the paper defines them, without a
planner; beside them the twins with the remembered map and A* subgoals (``td3dt+astar``,
``hitl+astar``, see :mod:`twinnav.twin.navigation`). Worlds are the built-in test scenes or the
public suite (:mod:`twinnav.sim.suite`); suite figures are given per family.
"""

from __future__ import annotations

from twinnav.sim.scenario import Scenario
from twinnav.sim.suite import family_names, suite_worlds

PAPER_METHODS = ("td3", "td3dt", "hitl")
PLANNER_METHODS = ("td3dt+astar", "hitl+astar")
LABELS = {
    "td3": "TD3",
    "td3dt": "TD3DT",
    "hitl": "assisted twin",
    "td3dt+astar": "TD3DT + planner",
    "hitl+astar": "assisted twin + planner",
}


def reproduce_methods(planner: str) -> tuple[str, ...]:
    """The paper's methods, and with ``planner`` "astar" the twins with the planner beside them."""
    return PAPER_METHODS + (PLANNER_METHODS if planner == "astar" else ())


def suite_scenarios(name: str, worlds: int, seed: int = 0) -> list[Scenario]:
    """The suite's worlds (``name``: a family or ``all``; ``worlds`` per family); raises a
    UserError naming the families for an unknown name."""
    return suite_worlds(name, worlds, seed)


def family_of(scenario: str) -> str:
    """``suite-u-trap-0-003`` -> ``u-trap``; a built-in or file scenario keeps its name."""
    if scenario.startswith("suite-"):
        for fam in sorted(family_names(), key=len, reverse=True):
            if scenario.startswith(f"suite-{fam}-"):
                return fam
    return scenario


def _rate(ms: list[dict], outcome: str) -> float | None:
    return sum(str(d["outcome"]) == outcome for d in ms) / len(ms) if ms else None


def _mean(xs: list[float]) -> float | None:
    return sum(xs) / len(xs) if xs else None


def _fmt(x: float | None, pct: bool = False) -> str:
    if x is None:
        return "-"
    return f"{100 * x:.0f} %" if pct else f"{x:.1f}"


def comparison_section(missions: list[dict], methods: tuple[str, ...], groups: str) -> str:
    """Markdown: every method side by side (success, collision, time-out, travel and mission time
    of successful missions, physical collisions), then success per ``groups`` ("scenario" or
    "family")."""
    head = "| | " + " | ".join(LABELS.get(m, m) for m in methods) + " |"
    sep = "|---|" + "---|" * len(methods)
    by = {m: [d for d in missions if d["method"] == m] for m in methods}
    rows = [
        ("Missions", lambda ms: str(len(ms))),
        ("Success", lambda ms: _fmt(_rate(ms, "success"), True)),
        ("Collision", lambda ms: _fmt(_rate(ms, "collision"), True)),
        ("Time-out / operator needed",
         lambda ms: _fmt(None if not ms else 1 - _rate(ms, "success") - _rate(ms, "collision"),
                         True)),
        ("Travel time of successes [s]",
         lambda ms: _fmt(_mean([d["travel_time_s"] for d in ms if d["outcome"] == "success"]))),
        ("Mission time of successes [s]",
         lambda ms: _fmt(_mean([d["mission_time_s"] for d in ms if d["outcome"] == "success"]))),
        ("Retrainings", lambda ms: str(sum(len(d["retrainings"]) for d in ms))),
        ("Physical collisions", lambda ms: str(sum(d["physical_collisions"] for d in ms))),
    ]  # fmt: skip
    lines = ["## The paper's methods and the twins with the planner", "", head, sep]
    lines += [f"| {name} | " + " | ".join(f(by[m]) for m in methods) + " |" for name, f in rows]
    key = family_of if groups == "family" else (lambda s: s)
    names = list(dict.fromkeys(key(d["scenario"]) for d in missions))
    lines += ["", f"## Success per {groups}", "", f"| {groups} | " + head[4:], sep]
    for g in names:
        cells = [_fmt(_rate([d for d in by[m] if key(d["scenario"]) == g], "success"), True)
                 for m in methods]  # fmt: skip
        lines.append(f"| `{g}` | " + " | ".join(cells) + " |")
    lines += [
        "",
        "Travel time: physical control steps x 0.1 s of the successful missions; mission time adds "
        "the time halted for retraining. Each method's successes are its own set of missions.",
    ]
    return "\n".join(lines) + "\n"


def per_family(reports: list, block) -> dict:
    """``block(reports)`` per suite family (the eval JSON's ``per_family``), without the
    block's own per-scenario breakdown."""
    fams = list(dict.fromkeys(family_of(r.scenario) for r in reports))
    out = {}
    for f in fams:
        b = block([r for r in reports if family_of(r.scenario) == f])
        b.pop("per_scenario", None)
        out[f] = b
    return out
