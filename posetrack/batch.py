"""Batch runs: one task per sequence (and mode), in this process or on Dask distributed.

A batch command (``track``, ``synth --suite``, ``evaluate``, ``sweep``) turns its work
into :class:`Task` s, each a module-level function and its arguments (both pickled to
the workers), and hands them to :func:`run_tasks`:

- ``jobs = 1`` without a scheduler (the default) runs them one after another in this
  process, exactly as a plain loop would: Dask is not imported, a task's exception
  propagates, and the caller's ``progress`` sees each task's own stages (frames).
- ``jobs = N > 1`` starts a ``distributed.LocalCluster`` of N single-threaded worker
  processes on this machine; ``scheduler = "tcp://host:8786"`` connects to a running
  Dask scheduler instead (its workers must see the same paths).  Each task runs on a
  worker; what it writes it writes there, with the atomic writes of
  :mod:`posetrack.io.atomic`, so a worker that dies mid-task leaves no half-written
  file, and the scheduler runs the task again elsewhere.  A task that raises is retried
  ``retries`` times; after that it is returned as a :class:`TaskFailure` naming the task,
  and the other tasks still finish.  ``progress`` counts finished tasks (stage
  ``"tasks"``).

Dask is an optional dependency (``pip install posetrack[cluster]``, which ``make install``
includes); asking for ``jobs > 1`` or a scheduler without it raises
:class:`~posetrack.errors.ConfigError`.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import signal
import threading
import time
import uuid
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Generic, TypeVar

from posetrack.errors import ConfigError, TasksFailed
from posetrack.progress import Progress, report

T = TypeVar("T")

__all__ = ["BatchParams", "Task", "TaskFailure", "raise_failures", "run_tasks"]

#: Stage name of the finished-task count that :func:`run_tasks` reports on a cluster.
TASKS_STAGE = "tasks"
#: Seconds between looks at the cluster while no task finishes (each a progress report).
_POLL_S = 0.2
#: Seconds the cluster gets to shut down after Ctrl-C before its workers are killed.
_STOP_TIMEOUT_S = 2.0


@dataclass(frozen=True)
class BatchParams:
    """Where and how a batch runs.

    Attributes
    ----------
    jobs : int
        Worker processes of a local cluster; 1 (the default) runs in this process.
    scheduler : str or None
        Address of a running Dask scheduler (``tcp://host:port``); overrides ``jobs``.
    retries : int
        How many times a task that raised is run again on a cluster before it is
        reported as failed.  A task whose worker dies is rescheduled by Dask itself (up
        to ``retries + 1`` lost workers: ``distributed.scheduler.allowed-failures``).
    connect_timeout_s : float
        How long to wait for the scheduler at ``scheduler``, seconds.
    """

    jobs: int = 1
    scheduler: str | None = None
    retries: int = 2
    connect_timeout_s: float = 30.0

    def __post_init__(self) -> None:
        if not isinstance(self.jobs, int) or self.jobs < 1:
            raise ConfigError(f"jobs must be an integer >= 1, got {self.jobs!r}")
        if self.scheduler is not None and not self.scheduler.strip():
            raise ConfigError("the scheduler address is empty")
        if not isinstance(self.retries, int) or self.retries < 0:
            raise ConfigError(f"retries must be an integer >= 0, got {self.retries!r}")
        if not (math.isfinite(self.connect_timeout_s) and self.connect_timeout_s > 0):
            raise ConfigError(f"connect_timeout_s must be > 0, got {self.connect_timeout_s}")

    @property
    def distributed(self) -> bool:
        """Whether the tasks run on Dask workers (not in this process)."""
        return self.jobs > 1 or self.scheduler is not None


@dataclass(frozen=True)
class Task(Generic[T]):
    """One unit of a batch: ``fn(*args)``.

    Attributes
    ----------
    name : str
        What the task is, for progress and failure messages (e.g. a sequence name).
    fn : callable
        A module-level function (it is pickled by reference to the workers).
    args : tuple
        Its arguments (pickled by value: paths, parameter dataclasses, strings).
    kwargs : dict
        Its keyword arguments (likewise).
    cost : float
        A guess of the task's work (e.g. frames × pixels): on a cluster the costliest
        tasks start first, so that a long one does not run alone at the end.
    """

    name: str
    fn: Callable[..., T]
    args: tuple[Any, ...] = ()
    kwargs: Mapping[str, Any] = field(default_factory=dict)
    cost: float = 0.0


@dataclass(frozen=True)
class TaskFailure:
    """A task that failed on a cluster after its retries.

    Attributes
    ----------
    name : str
        The task's name.
    message : str
        One line: the exception's type and message (or the lost worker's).
    """

    name: str
    message: str


def run_tasks(
    tasks: Sequence[Task[T]],
    params: BatchParams | None = None,
    *,
    progress: Progress | None = None,
    on_done: Callable[[int, T | TaskFailure], None] | None = None,
) -> list[T | TaskFailure]:
    """Run every task (module docstring), results in task order.

    Parameters
    ----------
    tasks : sequence of Task
    params : BatchParams, optional
        Default: one job, in this process.
    progress : Progress, optional
        In this process it is passed on to nobody (the tasks take their own); on a
        cluster it gets ``("tasks", done, total)`` as tasks finish.  It may raise
        :class:`~posetrack.errors.Interrupted`: the remaining tasks are cancelled.
    on_done : callable, optional
        Called with (task index, result or failure) as each task finishes, in the order
        they finish.

    Returns
    -------
    list
        Per task, its return value, or a :class:`TaskFailure` (cluster runs only: in
        this process an exception propagates).

    Examples
    --------
    >>> run_tasks([Task("two", pow, (2, 1)), Task("eight", pow, (2, 3))])
    [2, 8]
    """
    prm = params if params is not None else BatchParams()
    if not prm.distributed or not tasks:
        out: list[T | TaskFailure] = []
        for i, task in enumerate(tasks):
            value = task.fn(*task.args, **task.kwargs)
            out.append(value)
            if on_done is not None:
                on_done(i, value)
        return out
    return _run_on_dask(tasks, prm, progress, on_done)


def raise_failures(done: Sequence[object], total: int | None = None) -> None:
    """Raise :class:`~posetrack.errors.TasksFailed` if any of ``done`` is a TaskFailure
    (``total``: the run's task count, default ``len(done)``)."""
    failed = [(d.name, d.message) for d in done if isinstance(d, TaskFailure)]
    if failed:
        raise TasksFailed(failed, len(done) if total is None else total)


def _run_on_dask(
    tasks: Sequence[Task[T]],
    prm: BatchParams,
    progress: Progress | None,
    on_done: Callable[[int, T | TaskFailure], None] | None,
) -> list[T | TaskFailure]:
    """The cluster branch of :func:`run_tasks`."""
    try:
        import dask
        from distributed import Client, LocalCluster, as_completed
    except ImportError as exc:  # pragma: no cover - the cluster extra is installed in CI
        raise ConfigError(
            "parallel runs need Dask distributed: pip install 'posetrack[cluster]'"
        ) from exc
    results: dict[int, T | TaskFailure] = {}
    settings = {
        "distributed.scheduler.allowed-failures": prm.retries + 1,
        # the worker's sampling profiler takes the GIL every 10 ms
        "distributed.worker.profile.enabled": False,
        # Dask's default MALLOC_TRIM_THRESHOLD_ = 64 KiB fixes glibc's threshold, so that
        # every mid-size array is mapped and unmapped anew (page faults): the tracker
        # ran 1.7-2x slower per frame on such workers than in one process
        "distributed.nanny.pre-spawn-environ": _worker_env(),
    }
    with dask.config.set(settings):
        if prm.scheduler is not None:
            try:
                client = Client(prm.scheduler, timeout=f"{prm.connect_timeout_s}s")
            except OSError as err:
                raise ConfigError(
                    f"cannot reach the Dask scheduler at {prm.scheduler}: {err}"
                ) from err
            cluster = None
        else:
            with _workers_ignore_ctrl_c():
                cluster = LocalCluster(
                    n_workers=prm.jobs,
                    threads_per_worker=1,
                    processes=True,
                    dashboard_address=None,
                    silence_logs=logging.CRITICAL,
                )
            client = Client(cluster)
        # the local workers' processes, to be killed at once after Ctrl-C
        pids = list(client.run(os.getpid).values()) if cluster is not None else []
        futures: dict[Any, int] = {}
        stopped = False
        try:
            run = uuid.uuid4().hex[:8]
            order = sorted(range(len(tasks)), key=lambda k: -tasks[k].cost)  # stable
            for rank, i in enumerate(order):
                t = tasks[i]
                fut = client.submit(
                    t.fn, *t.args, **t.kwargs, key=f"posetrack-{run}-{i}-{t.name}",
                    retries=prm.retries, pure=False, priority=len(tasks) - rank,
                )  # fmt: skip
                futures[fut] = i
            report(progress, TASKS_STAGE, 0, len(tasks))
            finished = as_completed(list(futures))
            done = 0
            while done < len(tasks):
                batch = finished.next_batch(block=False)
                if not batch:
                    # nothing finished yet: a safe point to stop at (Ctrl-C) all the same
                    time.sleep(_POLL_S)
                    report(progress, TASKS_STAGE, done, len(tasks))
                    continue
                for fut in batch:
                    i = futures[fut]
                    value: T | TaskFailure
                    if fut.status == "finished":
                        value = fut.result()
                    else:
                        value = TaskFailure(tasks[i].name, _one_line(fut.exception()))
                    results[i] = value
                    done += 1
                    if on_done is not None:
                        on_done(i, value)
                    report(progress, TASKS_STAGE, done, len(tasks))
        except BaseException:
            stopped = True
            client.cancel(list(futures))
            raise
        finally:
            _close(client, cluster, pids if stopped else None)
    return [results[i] for i in range(len(tasks))]


def _close(client: Any, cluster: Any, kill: list[int] | None) -> None:
    """Close the client and a local cluster.  Stopped (Ctrl-C, an error here: ``kill``
    holds the local workers' process ids), the workers are killed first, since their
    tasks' results are not wanted, and closing gets :data:`_STOP_TIMEOUT_S`."""
    if kill is None:
        client.close()
        if cluster is not None:
            cluster.close()
        return
    # the scheduler of a local cluster lives in this process: its complaints about the
    # workers that are gone are no news
    logging.getLogger("distributed").setLevel(logging.CRITICAL + 1)
    for pid in kill:
        with contextlib.suppress(OSError):
            os.kill(pid, signal.SIGKILL)
    with contextlib.suppress(Exception):
        client.close(timeout=_STOP_TIMEOUT_S)
    if cluster is not None:
        with contextlib.suppress(Exception):
            cluster.close(timeout=_STOP_TIMEOUT_S)


def _one_line(err: BaseException | None) -> str:
    """``Type: first line of the message``."""
    if err is None:
        return "failed"
    text = str(err).strip().splitlines()
    return f"{type(err).__name__}: {text[0]}" if text else type(err).__name__


@contextlib.contextmanager
def _workers_ignore_ctrl_c() -> Iterator[None]:
    """Ignore SIGINT while the local workers start, so that they inherit the ignoring.

    Ctrl-C in a terminal reaches every process of the foreground group: the workers must
    leave it to this process, which cancels the tasks and closes the cluster.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def _worker_env() -> dict[str, str]:
    """Environment of the workers a nanny starts (Dask's ``pre-spawn-environ``, on top of
    this process' own, which they inherit): one thread for numpy's and numba's pools,
    and glibc's own malloc trimming (no ``MALLOC_TRIM_THRESHOLD_``)."""
    names = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")
    return dict.fromkeys(names, "1")
