"""``reproduce`` with the planner and the suite: the paper's three methods and the two twins with
the planner beside them, per-family success, one world of each family drawn."""

import json

from twinnav.experiments.reproduce import run


def test_reproduce_on_the_suite_reports_the_planner_methods_per_family(tiny_model, tmp_path):
    out = tmp_path / "repro"
    res = run(out, quick=True, seeds=1, model=str(tiny_model), workers=1, retrain_seconds=1,
              planner="astar", suite="u-trap", worlds=1, log=lambda *_: None)  # fmt: skip
    assert list(res["methods"]) == ["td3", "td3dt", "hitl", "td3dt+astar", "hitl+astar"]
    assert res["scenarios"] == ["suite-u-trap-0-000"] and res["suite"] == "u-trap"
    readme = (out / "README.md").read_text()
    assert "TD3DT + planner" in readme and "assisted twin + planner" in readme
    family_rows = [line for line in readme.splitlines() if line.startswith("| `u-trap` |")]
    assert len(family_rows) == 1 and family_rows[0].count("%") == 5
    assert "Table III" in readme  # the paper's table stays
    data = json.loads((out / "results.json").read_text())
    assert sorted(d["method"] for d in data["missions"]) == sorted(res["methods"])
    assert list(res["figures"]).count("Trajectories on suite-u-trap-0-000") == 1
