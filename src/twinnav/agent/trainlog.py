"""What a training run logs: ``metrics.csv``, ``eval.csv``, TensorBoard scalars, ``rewards.png``.

Every row of ``metrics.csv`` is one finished episode. Its learning columns are means over the
gradient updates done since the previous environment step that finished an episode (empty before
the first update); the same values go to TensorBoard (``tb/``, when the ``tensorboard`` package
of the ``tb`` extra is installed) under CleanRL-like tags, at the run's environment step:

============================  ===================  ===========================================
TensorBoard tag               metrics.csv column   meaning
============================  ===================  ===========================================
``losses/critic``             ``critic_loss``      importance-weighted loss of both critics
``losses/actor``              ``actor_loss``       actor loss (-Q1, plus behaviour cloning)
``values/qf1``, ``qf2``       ``q1_mean``, ...     mean Q of the batch's actions
``values/target``             ``target_mean``      mean TD target y
``td/mean``, ``td/max``       ``td_mean``, ...     |TD error| (larger of the two critics)
``priority/mean``, ``max``    ``priority_mean``..  priorities in the sum tree (stored slots)
``charts/noise_sigma``        ``sigma``            exploration noise (std of N(0, sigma))
``charts/sps``                ``sps``              environment steps per second (all worlds)
``charts/ups``                ``ups``              gradient updates per second
``charts/episode_return``     ``return``           the episode's return
``charts/success``            ``outcome``          1 for a success, else 0
``eval/<scenario>/success``   (``eval.csv``)       periodic evaluation's success rate
============================  ===================  ===========================================
"""

from __future__ import annotations

import csv
import importlib.util
import io
from pathlib import Path

import numpy as np

from twinnav.io import atomic_write, write_text

__all__ = ["EVAL_HEADER", "METRICS_HEADER", "CsvLog", "TrainLog", "UpdateStats", "plot_rewards"]

LEARNING_COLUMNS = {
    "critic_loss": "losses/critic",
    "actor_loss": "losses/actor",
    "q1_mean": "values/qf1",
    "q2_mean": "values/qf2",
    "target_mean": "values/target",
    "td_mean": "td/mean",
    "td_max": "td/max",
    "priority_mean": "priority/mean",
    "priority_max": "priority/max",
    "sps": "charts/sps",
    "ups": "charts/ups",
}
"""metrics.csv column -> TensorBoard tag, for the learning statistics."""

METRICS_HEADER = [
    "episode",
    "env_steps",
    "updates",
    "return",
    "length",
    "outcome",
    "sigma",
    "wall_s",
    *LEARNING_COLUMNS,
]
EVAL_HEADER = [
    "episode",
    "env_steps",
    "scenario",
    "success_rate",
    "collision_rate",
    "timeout_rate",
    "wall_s",
]

_FROM_UPDATE = {  # TD3.update's metric -> our column
    "losses/critic": "critic_loss",
    "losses/actor": "actor_loss",
    "values/q1_mean": "q1_mean",
    "values/q2_mean": "q2_mean",
    "values/target_mean": "target_mean",
    "td/abs_mean": "td_mean",
}


class UpdateStats:
    """Running sums of :meth:`TD3.update` metrics between two log rows."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self.sums: dict[str, float] = {}
        self.counts: dict[str, int] = {}
        self.td_max = float("-inf")

    def add(self, info: dict) -> None:
        for key, col in _FROM_UPDATE.items():
            if key in info:
                self.sums[col] = self.sums.get(col, 0.0) + float(info[key])
                self.counts[col] = self.counts.get(col, 0) + 1
        td = info.get("td_errors")
        if td is not None and len(td):
            self.td_max = max(self.td_max, float(np.max(td)))

    def means(self) -> dict[str, float]:
        """Column -> mean over the updates added since :meth:`reset` (only columns seen)."""
        out = {col: self.sums[col] / self.counts[col] for col in self.sums}
        if self.td_max > float("-inf"):
            out["td_max"] = self.td_max
        return out


class CsvLog:
    """Append-only CSV with a header; flushed per row so a killed run keeps its rows.

    A file written with an older header (a run resumed after an upgrade) is rewritten once with
    the new header, its rows keeping their values under the columns they had (the rest empty).
    """

    def __init__(self, path: Path, header: list[str]):
        self.header = header
        if path.exists() and path.stat().st_size > 0:
            _migrate(path, header)
        new = not path.exists() or path.stat().st_size == 0
        self.f = open(path, "a", newline="")  # noqa: SIM115
        self.w = csv.writer(self.f)
        if new:
            self.w.writerow(header)
            self.f.flush()

    def write(self, row) -> None:
        self.w.writerow(row)
        self.f.flush()

    def write_dict(self, row: dict) -> None:
        self.write(["" if row.get(k) is None else row[k] for k in self.header])

    def close(self) -> None:
        self.f.close()


def _migrate(path: Path, header: list[str]) -> None:
    rows = list(csv.reader(io.StringIO(path.read_text(encoding="utf-8", errors="replace"))))
    if not rows or rows[0] == header:
        return
    old = rows[0]
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(header)
    for row in rows[1:]:
        if len(row) != len(old):
            continue  # a row cut by a kill
        d = dict(zip(old, row, strict=True))
        w.writerow([d.get(k, "") for k in header])
    write_text(path, buf.getvalue())


def _fmt(x: float) -> str:
    return f"{x:.6g}"


class TrainLog:
    """Episode rows into ``metrics.csv`` and the same scalars into TensorBoard (if installed)."""

    def __init__(self, out: Path):
        self.metrics = CsvLog(out / "metrics.csv", METRICS_HEADER)
        self.evals = CsvLog(out / "eval.csv", EVAL_HEADER)
        self.stats = UpdateStats()
        self.tb = _tensorboard(out)
        self._learning: dict[str, float] = {}

    def step_done(self, env_steps: int, extra: dict[str, float]) -> None:
        """Close the window of update statistics at a step that finished episodes."""
        self._learning = {**self.stats.means(), **extra}
        self.stats.reset()
        if self.tb is not None:
            for col, value in self._learning.items():
                tag = LEARNING_COLUMNS.get(col, col)
                self.tb.add_scalar(tag, value, env_steps)

    def episode(self, row: dict, success: bool, sigma: float, env_steps: int) -> None:
        """One metrics.csv row (``row`` holds the episode's own columns)."""
        full = {**row, "sigma": f"{sigma:.4f}"}
        full.update({k: _fmt(v) for k, v in self._learning.items()})
        self.metrics.write_dict(full)
        if self.tb is not None:
            self.tb.add_scalar("charts/episode_return", float(row["return"]), env_steps)
            self.tb.add_scalar("charts/success", float(success), env_steps)
            self.tb.add_scalar("charts/noise_sigma", sigma, env_steps)

    def evaluation(self, row: list, success_rate: float, env_steps: int) -> None:
        self.evals.write(row)
        if self.tb is not None:
            self.tb.add_scalar(f"eval/{row[2]}/success", success_rate, env_steps)

    def close(self) -> None:
        self.metrics.close()
        self.evals.close()
        if self.tb is not None:
            self.tb.close()


def _tensorboard(out: Path):
    """A TensorBoard writer into ``out/tb`` when the ``tensorboard`` package is installed."""
    if importlib.util.find_spec("tensorboard") is None:
        return None
    from torch.utils.tensorboard import SummaryWriter  # optional extra (tb)

    return SummaryWriter(str(out / "tb"))


def plot_rewards(run: Path) -> None:
    """rewards.png: episode return (raw and a 50-episode mean) against episodes."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return
    with open(run / "metrics.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return
    ep = np.array([int(r["episode"]) for r in rows])
    ret = np.array([float(r["return"]) for r in rows])
    k = min(50, len(ret))
    smooth = np.convolve(ret, np.ones(k) / k, mode="valid")
    fig, ax = plt.subplots(figsize=(7, 4), dpi=150)
    ax.plot(ep, ret, color="#9bb7e0", lw=0.6, label="episode return")
    ax.plot(ep[k - 1 :], smooth, color="#1f4e9c", lw=2, label=f"mean of {k}")
    ax.set_xlabel("episode")
    ax.set_ylabel("return")
    ax.set_title(f"TD3 pre-training ({run.name})")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    fig.tight_layout()
    with atomic_write(run / "rewards.png") as f:
        fig.savefig(f, format="png")
    plt.close(fig)
