"""``twinnav demo``: the whole idea in one run, with the shipped model, in about a minute.

A twin mission on ``test-static`` (the paper's scene a, a layout the policy never saw) with the
``default`` reality gap; the shipped policy passes the paper's scene b (``test-close``) on its own,
so the demo uses the scene where it needs help. The pre-trained policy acts
in the twin; the safety check halts the physical robot when the clearance drops under 1 m or a
collision is predicted; the model retrains in the twin from that snapshot with a scripted operator
(or the person at the terminal, ``--operator keyboard``) steering the first steps; then it resumes.
Writes ``twin.gif``, ``summary.md`` and ``summary.json`` to the output folder.
"""

from __future__ import annotations

import time
from pathlib import Path

from twinnav.experiments.missions import (
    MissionHooks,
    load_pretrained,
    rehearsal_buffers,
    run_mission,
)
from twinnav.experiments.recording import MissionRecorder
from twinnav.human.operators import make_operator
from twinnav.io import write_json, write_text
from twinnav.outputs import check_report_folder
from twinnav.robots.reality import load_profile
from twinnav.sim.worlds import load_scenario
from twinnav.twin.retrain import RetrainSettings
from twinnav.twin.runtime import TwinSettings

REPORT_FILES = ("summary.json", "summary.md", "twin.gif")  # what a demo folder holds


def run(
    out: str | Path = "out/demo",
    scenario: str = "test-static",
    teleop: str = "scripted",
    reality: str = "default",
    seed: int = 0,
    model=None,
    retrain_seconds: float = 45.0,
    force: bool = False,
    retrain: RetrainSettings | None = None,
    planner: str = "none",
    drive_train: str = "auto",
) -> dict:
    """The demo mission into ``out``; a folder that holds a demo already needs ``force``.

    ``retrain`` replaces the retraining settings (``retrain_seconds`` then does not apply).
    """
    out = check_report_folder(out, REPORT_FILES, force)
    sc = load_scenario(scenario)
    load_profile(reality)  # a bad profile fails before the rehearsal is collected
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()

    def say(msg):
        print(f"[{time.perf_counter() - t0:5.1f} s] {msg}", flush=True)

    say(f"scenario {sc.name}: {' '.join(sc.description.split())}")
    pre = load_pretrained(model)
    say(f"model {pre.source}")
    say("collecting a rehearsal buffer of the pre-trained policy for retraining ...")
    buffers = rehearsal_buffers(pre.agent, pre.nav, seed=seed)
    human = make_operator("hitl", teleop, sc, seed)
    if teleop == "keyboard":
        say("you are the operator: when retraining starts, steer the virtual robot with the keys")
    recorder = MissionRecorder(sc, gif=str(out / "twin.gif"))
    seen = {"transitions": 0}

    def on_cycle(rt, verdict):
        recorder.on_cycle(rt, verdict)
        for tr in rt.modes.log[seen["transitions"] :]:
            say(f"{tr.source} -> {tr.target}: {tr.reason}")
        seen["transitions"] = len(rt.modes.log)

    def on_retrain(st):
        if st["episodes"] % 8 == 0:
            say(
                f"  retraining episode {st['episodes']}: last {st['last_outcome']}, return "
                f"{st['last_return']:.0f}, successes {st['successes']}, {st['seconds']:.0f} s"
            )

    try:
        settings = TwinSettings(
            retrain=retrain or RetrainSettings(max_seconds=retrain_seconds),
            planner=planner,
            drive_train=drive_train,
        )
        rep = run_mission(
            sc,
            "hitl",
            pre,
            reality=reality,
            seed=seed,
            human=human,
            buffers=buffers,
            measure_forgetting=True,
            settings=settings,
            hooks=MissionHooks(on_cycle=on_cycle, on_retrain=on_retrain),
        )
    finally:
        if hasattr(human, "close"):
            human.close()
        recorder.close()
    for tr in rep.transitions[seen["transitions"] :]:
        say(f"{tr.source} -> {tr.target}: {tr.reason}")
    say(f"mission over: {rep.outcome}")
    summary = rep.summary()
    print(summary)
    md = [
        f"# twinnav demo: {sc.name}",
        "",
        summary.replace("\n", "\n\n"),
        "",
        "![the mission](twin.gif)",
        "",
        "Left: the physical world (ground truth, for the picture only); right: the twin, the "
        "virtual robot at the odometry pose; red/green: obstacles within/beyond 1.5 m of the "
        "robot; orange: the safety check's look-ahead; light blue: the lidar (every 6th ray, "
        "every return a dot).",
    ]
    write_text(out / "summary.md", "\n".join(md) + "\n")
    write_json(out / "summary.json", rep.to_dict())
    say(f"wrote {out / 'twin.gif'}, {out / 'summary.md'}, {out / 'summary.json'}")
    return rep.to_dict()


def main(args) -> int:
    run(
        out=args.out,
        scenario=args.scenario,
        teleop=args.operator,
        reality=args.reality,
        seed=args.seed,
        model=args.model,
        retrain_seconds=args.retrain_seconds,
        force=getattr(args, "force", False),
        planner=getattr(args, "planner", "none"),
        drive_train=getattr(args, "drive_train", "auto"),
    )
    return 0
