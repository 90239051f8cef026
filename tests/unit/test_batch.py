"""``posetrack.batch``: the serial path, parameters, failures and their exit code."""

from __future__ import annotations

import operator
import subprocess
import sys

import pytest
from click.testing import CliRunner
from posetrack_cli.main import EXIT_TASKS_FAILED, PosetrackGroup

from posetrack.batch import BatchParams, Task, TaskFailure, raise_failures, run_tasks
from posetrack.errors import ConfigError, TasksFailed


def test_serial_results_come_in_task_order_with_on_done() -> None:
    seen: list[tuple[int, object]] = []
    tasks = [Task(f"t{i}", operator.mul, (i, 10)) for i in range(4)]
    assert run_tasks(tasks, on_done=lambda i, v: seen.append((i, v))) == [0, 10, 20, 30]
    assert seen == [(0, 0), (1, 10), (2, 20), (3, 30)]


def test_serial_exceptions_propagate_as_before() -> None:
    with pytest.raises(ZeroDivisionError):
        run_tasks([Task("ok", operator.add, (1, 1)), Task("bad", operator.truediv, (1, 0))])


def test_no_task_starts_no_cluster() -> None:
    assert run_tasks([], BatchParams(jobs=8)) == []


def test_a_serial_run_and_the_track_command_do_not_import_dask() -> None:
    code = (
        "import sys, operator\n"
        "from posetrack.batch import Task, run_tasks\n"
        "import posetrack_cli.track, posetrack_cli.sweep, posetrack_cli.synth\n"
        "assert run_tasks([Task('a', operator.add, (1, 2))]) == [3]\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('dask', 'distributed')))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize(
    ("kwargs", "text"),
    [
        ({"jobs": 0}, "jobs must be an integer >= 1"),
        ({"jobs": 2.0}, "jobs must be an integer >= 1"),
        ({"scheduler": " "}, "scheduler address is empty"),
        ({"retries": -1}, "retries must be an integer >= 0"),
        ({"connect_timeout_s": 0.0}, "connect_timeout_s must be > 0"),
    ],
)
def test_bad_batch_parameters_are_refused(kwargs: dict[str, object], text: str) -> None:
    with pytest.raises(ConfigError, match=text):
        BatchParams(**kwargs)  # type: ignore[arg-type]


def test_distributed_means_more_than_one_job_or_a_scheduler() -> None:
    assert not BatchParams().distributed
    assert BatchParams(jobs=2).distributed
    assert BatchParams(scheduler="tcp://127.0.0.1:8786").distributed


def test_raise_failures_names_every_failed_task() -> None:
    raise_failures([1, 2])  # nothing failed: nothing raised
    done = [1, TaskFailure("walk", "ValueError: bad frame 3"), TaskFailure("jump", "KilledWorker")]
    with pytest.raises(TasksFailed) as info:
        raise_failures(done, total=5)
    assert info.value.failures == [("walk", "ValueError: bad frame 3"), ("jump", "KilledWorker")]
    assert str(info.value) == "2 of 5 tasks failed; the others were written"


def test_failed_tasks_exit_3_with_one_line_each() -> None:
    group = PosetrackGroup("posetrack")

    @group.command("boom")
    def boom() -> None:
        raise TasksFailed([("walk", "ValueError: bad"), ("jump", "KilledWorker: lost")], 4)

    r = CliRunner().invoke(group, ["boom"])
    assert r.exit_code == EXIT_TASKS_FAILED == 3
    assert r.output.splitlines() == [
        "posetrack: error: task walk failed: ValueError: bad",
        "posetrack: error: task jump failed: KilledWorker: lost",
        "posetrack: error: 2 of 4 tasks failed; the others were written",
    ]


def test_local_cluster_reports_a_failed_task_and_finishes_the_others() -> None:
    pytest.importorskip("distributed")
    tasks = [Task("div", operator.truediv, (1, 0)), Task("add", operator.add, (2, 3))]
    steps: list[tuple[str, int, int]] = []
    done = run_tasks(
        tasks, BatchParams(jobs=2, retries=1), progress=lambda s, d, t: steps.append((s, d, t))
    )
    assert done[1] == 5
    assert done[0] == TaskFailure("div", "ZeroDivisionError: division by zero")
    assert steps[0] == ("tasks", 0, 2) and steps[-1] == ("tasks", 2, 2)
