"""One execution layer for missions, evaluation batches and training runs: a local process pool
(the default, embedded) or a Ray cluster (the optional ``ray`` extra, imported only when asked).

A :class:`Task` names its function by import path (``"module:function"``) and carries JSON-able
inputs; the function is called as ``fn(inputs, workdir)`` and returns a JSON-able dict. Files the
function writes under ``workdir`` come back to the driver into ``Task.dest``: on the pool the
workdir *is* ``dest`` (one machine); on Ray the workdir is node-local scratch and its files travel
as a zip inside the task's result (the object store), so nodes need share no filesystem. An
earlier, interrupted ``dest`` travels to the worker the same way, so a run resumes from it.

Faults: a worker process or node that dies mid-task fails the attempt with a system error and the
driver submits the task again, at most ``max_retries`` times (each retry is in the record); a
:class:`~twinnav.errors.TwinnavError` raised by the task is its own bad input and fails it once,
with its message; Ctrl-C cancels what has not finished and keeps what has.
"""

from __future__ import annotations

import contextlib
import importlib
import io
import multiprocessing
import os
import shutil
import socket
import sys
import tempfile
import time
import traceback
import uuid
import zipfile
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path

from twinnav.errors import TwinnavError, UserError

__all__ = [
    "Outcome",
    "PoolBackend",
    "RayBackend",
    "Task",
    "TaskFailed",
    "make_backend",
    "current_attempt",
    "probe",
    "raise_failures",
    "retry_report",
    "run_tasks",
    "worker_cache",
]


@dataclass(frozen=True)
class Task:
    """A unit of work: ``fn`` ("module:function") called with JSON-able ``inputs``."""

    key: str
    """Unique name of the task in its batch (also its scratch folder's name)."""
    fn: str
    inputs: dict = field(default_factory=dict)
    dest: Path | None = None
    """Driver-side folder that receives the task's files (None: the task writes none)."""


@dataclass
class Outcome:
    """What became of a task: ``status`` ok, error (its own TwinnavError), failed (a bug) or
    cancelled; ``attempts`` counts the tries, ``retries`` says why each retry happened."""

    key: str
    status: str
    result: dict | None = None
    error: BaseException | None = None
    message: str = ""
    worker: dict = field(default_factory=dict)
    attempts: int = 0
    retries: list[str] = field(default_factory=list)

    def record(self) -> dict:
        """A JSON-able summary (for results files)."""
        return {
            "key": self.key,
            "status": self.status,
            "message": self.message,
            "worker": self.worker,
            "attempts": self.attempts,
            "retries": self.retries,
        }


class TaskFailed(UserError):
    """A task failed; the message names the task and its error."""


# -- the worker side ---------------------------------------------------------------------------

_CACHE: dict = {}
_ATTEMPT = [1]


def current_attempt() -> int:
    """The attempt (1, 2, ...) of the task running in this process."""
    return _ATTEMPT[0]


def worker_cache(key, factory: Callable):
    """``factory()`` once per worker process (a pool process or a reused Ray worker)."""
    if key not in _CACHE:
        _CACHE[key] = factory()
    return _CACHE[key]


def _worker_identity() -> dict:
    out = {"host": socket.gethostname(), "pid": os.getpid()}
    ray = sys.modules.get("ray")
    if ray is not None and ray.is_initialized():
        out["node_id"] = ray.get_runtime_context().get_node_id()
    return out


def _resolve(fn: str) -> Callable:
    mod, _, name = fn.partition(":")
    return getattr(importlib.import_module(mod), name)


def _zip_dir(folder: Path) -> bytes | None:
    files = [p for p in sorted(folder.rglob("*")) if p.is_file()]
    if not files:
        return None
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as z:
        for p in files:
            z.write(p, p.relative_to(folder).as_posix())
    return buf.getvalue()


def _unzip(data: bytes, folder: Path) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    root = folder.resolve()
    with zipfile.ZipFile(io.BytesIO(data)) as z:
        for name in z.namelist():
            target = (folder / name).resolve()
            if root not in target.parents:  # a zip from our own tasks; refuse paths outside
                raise UserError(f"task files: {name!r} is outside the task folder")
        z.extractall(folder)


def execute(task: Task, workdir: str | None, files_in, ship: bool, job: str, attempt: int = 1):
    """Run one task in this process; returns ("ok"|"error", payload, worker, files_out).

    ``workdir`` None means node-local scratch (kept across retries of the same job on the node);
    with ``files_in`` (a zip of the driver's ``dest``) an empty scratch starts from those files.
    """
    scratch = Path(tempfile.gettempdir()) / "twinnav-tasks" / job / _safe(task.key)
    wd = Path(workdir) if workdir else scratch
    wd.mkdir(parents=True, exist_ok=True)
    if files_in and not any(wd.iterdir()):
        _unzip(files_in, wd)
    worker = _worker_identity()
    _ATTEMPT[0] = attempt
    try:
        result = _resolve(task.fn)(task.inputs, wd)
    except TwinnavError as e:
        shutil.rmtree(scratch, ignore_errors=True)
        return "error", e, worker, None
    files = _zip_dir(wd) if ship else None
    shutil.rmtree(scratch, ignore_errors=True)
    with contextlib.suppress(OSError):
        scratch.parent.rmdir()  # the job's folder, once its last task on this node is gone
    return "ok", result, worker, files


def _safe(key: str) -> str:
    return "".join(c if c.isalnum() or c in "-_.=" else "_" for c in key)


PROBE_FN = "twinnav.experiments.execution:probe"


def probe(inputs: dict, workdir: Path) -> dict:
    """The layer's own check task: sleeps ``sleep_s``, raises a UserError for ``fail``, writes
    ``files`` ({name: text}), and with ``die_first`` kills its own process on the first attempt
    (a worker lost mid-task); returns its inputs' ``value`` and the attempt it ran in."""
    attempt = current_attempt()
    for name, text in inputs.get("files", {}).items():
        (workdir / name).write_text(text)
    if inputs.get("fail"):
        raise UserError(f"probe: {inputs['fail']}")
    if inputs.get("die_first") and attempt == 1:
        os.kill(os.getpid(), 9)
    if inputs.get("sleep_s"):
        time.sleep(float(inputs["sleep_s"]))
    return {"value": inputs.get("value"), "attempt": attempt}


# -- backends ----------------------------------------------------------------------------------


class PoolBackend:
    """Local worker processes (``concurrent.futures``); the task writes into ``dest`` itself."""

    ships_files = False

    def __init__(self, workers: int | None = None):
        self.workers = workers or max(1, len(os.sched_getaffinity(0)))
        self.pool: ProcessPoolExecutor | None = None

    def describe(self) -> str:
        return f"{self.workers} local worker process(es)"

    def slots(self) -> int:
        return self.workers

    def submit(self, task: Task, files_in, job: str, attempt: int):
        if self.pool is None:
            # forkserver: workers fork from a clean server, never from a driver whose torch or
            # OpenMP threads are running (a fork of those can deadlock in the child)
            ctx = multiprocessing.get_context("forkserver")
            self.pool = ProcessPoolExecutor(self.workers, mp_context=ctx)
        dest = str(task.dest) if task.dest else None
        return self.pool.submit(execute, task, dest, None, False, job, attempt)

    def wait(self, handles, timeout: float):
        done, _ = wait(handles, timeout=timeout, return_when=FIRST_COMPLETED)
        return list(done)

    def result(self, handle):
        """(status, payload, worker, files) or raise; a system fault raises ``_Lost``."""
        try:
            return handle.result()
        except BrokenProcessPool as e:
            self.reset()
            raise _Lost(f"worker process died ({e.__class__.__name__})") from None

    def reset(self) -> None:
        if self.pool is not None:
            self.pool.shutdown(wait=False, cancel_futures=True)
            self.pool = None

    def cancel(self, handles) -> None:
        for h in handles:
            h.cancel()
        if self.pool is not None:
            for p in list(getattr(self.pool, "_processes", {}).values()):
                with contextlib.suppress(Exception):
                    p.terminate()
        self.reset()

    def close(self) -> None:
        if self.pool is not None:
            self.pool.shutdown(wait=True)
            self.pool = None


class RayBackend:
    """Plain Ray tasks on a cluster (``address``: "auto" or a cluster's address, or a running
    ``ray.init`` left as it is); files travel in the result, never a shared path."""

    ships_files = True

    def __init__(self, address: str | None = "auto", num_cpus: float = 1.0):
        try:
            import ray
        except ImportError:
            raise UserError(
                "--ray: Ray is not installed (pip install 'twinnav[ray]' on every node)"
            ) from None
        self.ray = ray
        if not ray.is_initialized():
            kw = {} if address in (None, "auto") else {"address": address}
            try:
                ray.init(**kw)
            except (ConnectionError, RuntimeError, ValueError) as e:
                raise UserError(f"--ray {address}: cannot connect: {e}") from None
        self.remote = ray.remote(num_cpus=num_cpus, max_retries=0)(execute)

    def describe(self) -> str:
        n = len([x for x in self.ray.nodes() if x.get("Alive")])
        return f"Ray, {n} node(s), {self.slots()} CPU(s)"

    def slots(self) -> int:
        # twice the cluster's CPUs in flight: the next task waits in Ray's queue, not ours
        return 2 * max(1, int(self.ray.cluster_resources().get("CPU", 1)))

    def submit(self, task: Task, files_in, job: str, attempt: int):
        return self.remote.remote(task, None, files_in, True, job, attempt)

    def wait(self, handles, timeout: float):
        done, _ = self.ray.wait(list(handles), num_returns=1, timeout=timeout)
        return done

    def result(self, handle):
        exc = self.ray.exceptions
        lost = tuple(
            getattr(exc, n)
            for n in ("WorkerCrashedError", "NodeDiedError", "ObjectLostError", "OutOfMemoryError")
            if hasattr(exc, n)
        )
        try:
            return self.ray.get(handle)
        except lost as e:
            raise _Lost(f"{e.__class__.__name__}") from None
        except exc.RayTaskError as e:
            cause = getattr(e, "cause", None)
            raise cause if isinstance(cause, BaseException) else e from None

    def cancel(self, handles) -> None:
        for h in handles:
            with contextlib.suppress(Exception):
                self.ray.cancel(h, force=True)

    def close(self) -> None:
        pass


class _Lost(Exception):
    """An attempt lost to a system fault (a dead worker or node): worth a retry."""


def make_backend(workers: int | None = None, ray: str | None = None):
    """The backend the ``--workers`` / ``--ray`` options ask for."""
    if ray:
        return RayBackend(ray)
    if workers is not None and workers < 1:
        raise UserError(f"--workers: must be >= 1, got {workers}")
    return PoolBackend(workers)


# -- the driver --------------------------------------------------------------------------------


def run_tasks(
    tasks: Iterable[Task],
    backend=None,
    *,
    max_retries: int = 2,
    on_done: Callable[[Outcome], None] | None = None,
    log: Callable[[str], None] = lambda m: None,
    close: bool = True,
) -> list[Outcome]:
    """Run ``tasks`` on ``backend`` (default: the pool); outcomes in task order.

    At most ``backend.slots()`` tasks are in flight (so a lost pool or a Ctrl-C touches few);
    ``on_done`` sees each outcome as it finishes, before the next is awaited; ``close=False``
    keeps the backend's workers for another batch.
    """
    tasks = list(tasks)
    if len({t.key for t in tasks}) != len(tasks):
        raise UserError("tasks: keys must be unique")
    backend = backend or PoolBackend()
    job = uuid.uuid4().hex[:12]
    outcomes = {t.key: Outcome(t.key, "pending") for t in tasks}
    queue = list(tasks)
    running: dict = {}  # handle -> task

    def start(t: Task) -> None:
        files_in = None
        if backend.ships_files and t.dest is not None and t.dest.is_dir():
            files_in = _zip_dir(t.dest)
        outcomes[t.key].attempts += 1
        running[backend.submit(t, files_in, job, outcomes[t.key].attempts)] = t

    try:
        while queue or running:
            while queue and len(running) < backend.slots():
                start(queue.pop(0))
            for h in backend.wait(list(running), timeout=1.0):
                t = running.pop(h)
                out = outcomes[t.key]
                try:
                    status, payload, worker, files = backend.result(h)
                except _Lost as e:
                    if out.attempts <= max_retries:
                        out.retries.append(f"attempt {out.attempts}: {e}")
                        log(f"{t.key}: {e}; retrying (attempt {out.attempts + 1})")
                        queue.insert(0, t)
                        continue
                    out.status, out.message = "failed", f"{e} (after {out.attempts} attempts)"
                except Exception as e:  # a bug in the task: fail once, with its traceback
                    out.status, out.error = "failed", e
                    out.message = "".join(traceback.format_exception_only(e)).strip()
                else:
                    out.worker = worker
                    if status == "ok":
                        out.status, out.result = "ok", payload
                        if files is not None and t.dest is not None:
                            _unzip(files, t.dest)
                    else:
                        out.status, out.error, out.message = "error", payload, str(payload)
                if out.status == "pending":
                    continue
                if on_done is not None:
                    on_done(out)
    except KeyboardInterrupt:
        backend.cancel(list(running))
        for t in list(running.values()) + queue:
            outcomes[t.key].status = "cancelled"
        running.clear()
        raise
    finally:
        if running:
            backend.cancel(list(running))
        if close:
            backend.close()
    return [outcomes[t.key] for t in tasks]


def raise_failures(outcomes: list[Outcome]) -> None:
    """Raise the first failure: its own TwinnavError as is, anything else as TaskFailed."""
    for o in outcomes:
        if o.status == "error" and isinstance(o.error, TwinnavError):
            raise o.error
        if o.status in ("error", "failed"):
            raise TaskFailed(f"task {o.key}: {o.message}")


def retry_report(outcomes: list[Outcome]) -> list[str]:
    """One line per retried task: which, how often, why."""
    return [f"{o.key}: {'; '.join(o.retries)}" for o in outcomes if o.retries]
