"""Trials through executor plugins: determinism, streaming, failures, interruption,
and the conformance checks for executors, planners, tasks and object sources."""

from __future__ import annotations

import io
import os
import signal
import subprocess
import sys
import textwrap
import time
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pydantic import BaseModel, ConfigDict
from rich.console import Console
from rich.progress import Progress

from manip_plugins.executors.dask import DaskExecutor
from manip_plugins.executors.local import LocalExecutor
from manipcli import plugins
from manipcli.config import ExecutorConfig, resolve
from manipcli.errors import BadInput
from manipcli.executors.run import TrialError, make_executor, run_trials
from manipcli.extension_points import (
    Executor,
    ObjectSource,
    Planner,
    PlanningProblem,
    PlanResult,
    Task,
)
from manipcli.testing_plugins import (
    check_executor,
    check_object_source,
    check_planner,
    check_task,
    conformance_trial,
    crash_trial,
    detour_problem,
    sleep_trial,
)

SEED = 7
N_TRIALS = 24


@pytest.fixture(scope="module")
def dask_executor() -> Iterator[DaskExecutor]:
    executor = DaskExecutor(workers=2)
    yield executor
    executor.close()


@pytest.fixture()
def registered() -> Iterator[None]:
    """The built-in executors by name, whether or not the package is installed."""
    plugins.register("executors", "local", LocalExecutor)
    plugins.register("executors", "dask", DaskExecutor)
    yield
    plugins.unregister("executors", "local")
    plugins.unregister("executors", "dask")


def _alive(pid: int) -> bool:
    """True while ``pid`` runs (a zombie awaiting its reaper counts as gone)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except FileNotFoundError:
        return False
    state = next(
        (line.split()[1] for line in status.splitlines() if line.startswith("State:")), "?"
    )
    return state not in ("Z", "X")


def _wait_gone(pids: Iterable[int], seconds: float = 10.0) -> list[int]:
    deadline = time.monotonic() + seconds
    left = [p for p in pids if _alive(p)]
    while left and time.monotonic() < deadline:
        time.sleep(0.05)
        left = [p for p in left if _alive(p)]
    return left


# ======================================================================================
# the built-in executors conform


def test_local_executor_conforms() -> None:
    check_executor(LocalExecutor)


def test_dask_executor_conforms() -> None:
    check_executor(DaskExecutor)


def test_dask_local_cluster_listens_on_loopback_only(dask_executor: DaskExecutor) -> None:
    client = dask_executor._ensure_client()
    info = client.scheduler_info()
    addresses = [info["address"], *info["workers"]]
    assert len(info["workers"]) == 2
    assert all(a.startswith("tcp://127.0.0.1:") for a in addresses), addresses


# ======================================================================================
# run_trials


def test_results_identical_whatever_executor_and_workers(dask_executor: DaskExecutor) -> None:
    payloads = [{"k": i} for i in range(N_TRIALS)]
    runs = {}
    with LocalExecutor(workers=1) as one, LocalExecutor(workers=2) as two:
        runs["local-1"] = run_trials(
            conformance_trial, payloads, seed=SEED, executor=one, progress=False
        )
        runs["local-2"] = run_trials(
            conformance_trial, payloads, seed=SEED, executor=two, progress=False
        )
    runs["dask-2"] = run_trials(
        conformance_trial, payloads, seed=SEED, executor=dask_executor, progress=False
    )
    assert runs["local-1"] == runs["local-2"] == runs["dask-2"]
    assert [r["index"] for r in runs["local-1"]] == list(range(N_TRIALS))
    assert [r["payload"] for r in runs["local-1"]] == payloads
    # Each trial has its own stream, and the run seed changes every one of them.
    draws = [tuple(r["draws"]) for r in runs["local-1"]]
    assert len(set(draws)) == N_TRIALS
    with LocalExecutor(workers=1) as one:
        other = run_trials(conformance_trial, payloads, seed=SEED + 1, executor=one, progress=False)
    assert all(a["draws"] != b["draws"] for a, b in zip(other, runs["local-1"], strict=True))


@pytest.mark.parametrize("workers", [1, 2])
def test_on_result_streams_every_trial_once(workers: int) -> None:
    calls: list[tuple[int, dict]] = []
    with LocalExecutor(workers=workers) as executor:
        results = run_trials(
            conformance_trial,
            [None] * N_TRIALS,
            seed=SEED,
            executor=executor,
            on_result=lambda i, r: calls.append((i, r)),
            progress=False,
        )
    assert sorted(i for i, _ in calls) == list(range(N_TRIALS))
    assert all(results[i] == r for i, r in calls)


def test_progress_task_counts_every_trial() -> None:
    bar = Progress(console=Console(file=io.StringIO(), force_terminal=True))
    with bar, LocalExecutor(workers=1) as executor:
        run_trials(
            conformance_trial,
            [None] * 5,
            seed=SEED,
            executor=executor,
            progress=bar,
            description="grasps",
        )
    (task,) = bar.tasks
    assert (task.description, task.total, task.completed) == ("grasps", 5, 5)


@pytest.mark.parametrize("which", ["local-1", "local-2", "dask"])
def test_failing_trial_surfaces_with_its_index(which: str, dask_executor: DaskExecutor) -> None:
    payloads = [{"fail": i == 5} for i in range(10)]
    finished: list[int] = []
    executor = dask_executor if which == "dask" else LocalExecutor(workers=int(which[-1]))
    try:
        with pytest.raises(
            TrialError, match="trial 5 failed: ValueError: trial 5 was asked to fail"
        ) as err:
            run_trials(
                conformance_trial,
                payloads,
                seed=SEED,
                executor=executor,
                on_result=lambda i, r: finished.append(i),
                progress=False,
            )
        assert err.value.position == 5
        assert isinstance(err.value.cause, ValueError)
        assert 5 not in finished
        # The executor stays usable after a failed run.
        again = run_trials(
            conformance_trial, [None] * 3, seed=SEED, executor=executor, progress=False
        )
        assert [r["index"] for r in again] == [0, 1, 2]
    finally:
        if which != "dask":
            executor.close()


def test_dead_worker_is_reported_and_pool_replaced() -> None:
    with LocalExecutor(workers=2) as executor:
        with pytest.raises(TrialError, match="a worker process died"):
            run_trials(
                crash_trial,
                [i == 4 for i in range(8)],
                seed=SEED,
                executor=executor,
                progress=False,
            )
        again = run_trials(crash_trial, [False] * 4, seed=SEED, executor=executor, progress=False)
    assert [r["index"] for r in again] == [0, 1, 2, 3]


def test_interrupt_closes_local_workers() -> None:
    """KeyboardInterrupt (here raised by on_result) stops the pool, results so far kept."""
    import multiprocessing

    seen: list[int] = []
    workers: list[int] = []
    # Other tests' processes (a dask cluster) may be children of this process too.
    before = {p.pid for p in multiprocessing.active_children()}

    def on_result(index: int, result: dict) -> None:
        seen.append(index)
        if len(seen) == 3:
            workers.extend(p.pid for p in multiprocessing.active_children() if p.pid not in before)
            raise KeyboardInterrupt

    executor = LocalExecutor(workers=2)
    with pytest.raises(KeyboardInterrupt):
        run_trials(
            sleep_trial,
            [0.05] * 200,
            seed=SEED,
            executor=executor,
            on_result=on_result,
            progress=False,
        )
    assert len(seen) == 3
    assert len(workers) == 2
    assert _wait_gone(workers) == []
    executor.close()  # idempotent after the interrupt


def test_ctrl_c_leaves_no_worker_processes(tmp_path: Path) -> None:
    """A real SIGINT to the whole process group, as Ctrl-C in a terminal sends."""
    script = tmp_path / "interrupted.py"
    script.write_text(
        textwrap.dedent("""
        import multiprocessing, sys
        from manip_plugins.executors.local import LocalExecutor
        from manipcli.executors.run import run_trials
        from manipcli.testing_plugins import sleep_trial

        def on_result(index, result):
            if index == 0:
                pids = [p.pid for p in multiprocessing.active_children()]
                print(" ".join(map(str, pids)), flush=True)

        if __name__ == "__main__":
            # Trial 0 ends at once and leaves its worker idle; trial 1 would run a minute.
            run_trials(sleep_trial, [0.0, 60.0], seed=0, executor=LocalExecutor(workers=2),
                       on_result=on_result, progress=False)
    """)
    )
    proc = subprocess.Popen(
        [sys.executable, str(script)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group, as a terminal's foreground job
        env={**os.environ},
    )
    pids: list[int] = []
    try:
        line = proc.stdout.readline()
        pids = [int(p) for p in line.split()]
        assert len(pids) == 2, line
        os.killpg(proc.pid, signal.SIGINT)
        _, stderr = proc.communicate(timeout=20)
        assert proc.returncode != 0
        assert "KeyboardInterrupt" in stderr
        # Only the parent reports the interrupt: the workers, idle or busy, ignore SIGINT
        # and the parent stops them.
        assert stderr.count("Traceback") == 1, stderr
        assert _wait_gone(pids) == []
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        for pid in pids:
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)


def test_interrupt_closes_dask_cluster() -> None:
    executor = DaskExecutor(workers=2)
    client = executor._ensure_client()
    worker_pids = list(client.run(os.getpid).values())
    seen: list[int] = []

    def on_result(index: int, result: dict) -> None:
        seen.append(index)
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_trials(
            sleep_trial,
            [0.05] * 50,
            seed=SEED,
            executor=executor,
            on_result=on_result,
            progress=False,
        )
    assert len(seen) == 1
    assert executor._client is None and executor._cluster is None
    assert _wait_gone(worker_pids) == []


# ======================================================================================
# make_executor


def test_make_executor_from_executor_config(registered: None) -> None:
    executor = make_executor(ExecutorConfig(name="local", workers=3))
    assert isinstance(executor, LocalExecutor)
    assert executor.n_workers == 3
    executor.close()


def test_make_executor_validates_plugin_section(registered: None, tmp_path: Path) -> None:
    resolved = resolve(
        sets=[
            "executor.name=dask",
            "executor.workers=2",
            "plugins.executors.dask.connect_timeout=3",
        ],
        env={},
        cwd=tmp_path,
    )
    executor = make_executor(resolved)
    assert isinstance(executor, DaskExecutor)
    assert (executor.workers, executor.config.connect_timeout) == (2, 3.0)
    assert executor._client is None  # no cluster until trials run

    bad = resolve(
        sets=["executor.name=dask", "plugins.executors.dask.conect_timeout=3"], env={}, cwd=tmp_path
    )
    with pytest.raises(BadInput, match="did you mean 'plugins.executors.dask.connect_timeout'"):
        make_executor(bad)


def test_make_executor_rejects_unknown_and_contradictory(registered: None) -> None:
    with pytest.raises(BadInput, match="unknown executor 'locl'.*did you mean 'local'"):
        make_executor(ExecutorConfig(name="locl"))
    with pytest.raises(BadInput, match="'local' executor has none"):
        make_executor(ExecutorConfig(name="local", scheduler="tcp://127.0.0.1:8786"))


def test_unreachable_scheduler_is_bad_input() -> None:
    import socket

    with socket.socket() as s:  # a loopback port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    executor = DaskExecutor(
        DaskExecutor.Config(connect_timeout=1.0), scheduler=f"tcp://127.0.0.1:{port}"
    )
    with pytest.raises(BadInput, match="cannot reach the dask scheduler"):
        list(executor.map_unordered(conformance_trial, []))
    executor.close()


def test_executor_modules_import_no_heavy_packages() -> None:
    code = (
        "import sys, manip_plugins.executors.dask, manip_plugins.executors.local, "
        "manipcli.executors.run; "
        "print(sorted(m for m in ('dask', 'distributed', 'rich') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


# ======================================================================================
# broken executors fail check_executor


class _Sequential(Executor):
    name = "sequential"

    def map_unordered(self, fn: Callable, items: Iterable) -> Iterator[tuple[int, Any]]:
        for position, item in enumerate(items):
            try:
                yield position, fn(item)
            except Exception as exc:
                raise TrialError(position, exc) from exc


class _SamePosition(_Sequential):
    def map_unordered(self, fn: Callable, items: Iterable) -> Iterator[tuple[int, Any]]:
        for _, result in super().map_unordered(fn, items):
            yield 0, result


class _Eager(_Sequential):
    def map_unordered(self, fn: Callable, items: Iterable) -> Iterator[tuple[int, Any]]:
        return super().map_unordered(fn, list(items))


class _Renumbered(_Sequential):
    """Runs the items in reverse but reports positions of the reversed list."""

    def map_unordered(self, fn: Callable, items: Iterable) -> Iterator[tuple[int, Any]]:
        items = list(items)[::-1]
        return super().map_unordered(fn, items)


class _Swallowing(_Sequential):
    def map_unordered(self, fn: Callable, items: Iterable) -> Iterator[tuple[int, Any]]:
        for position, item in enumerate(items):
            try:
                yield position, fn(item)
            except Exception:  # noqa: BLE001 - this executor is broken on purpose
                yield position, None


class _RawError(_Sequential):
    def map_unordered(self, fn: Callable, items: Iterable) -> Iterator[tuple[int, Any]]:
        for position, item in enumerate(items):
            yield position, fn(item)


class _CloseTwiceFails(_Sequential):
    def close(self) -> None:
        if getattr(self, "_closed", False):
            raise RuntimeError("already closed")
        self._closed = True


def test_sequential_reference_executor_conforms() -> None:
    check_executor(_Sequential)


@pytest.mark.parametrize(
    ("broken", "message"),
    [
        (_SamePosition, "yielded twice"),
        (_Eager, "consumed 1000 items"),
        (_Renumbered, "differs from calling the function directly"),
        (_Swallowing, "was not reported"),
        (_RawError, "must raise manipcli.executors.run.TrialError"),
        (_CloseTwiceFails, "second close"),
    ],
)
def test_broken_executor_fails_check(broken: type[Executor], message: str) -> None:
    with pytest.raises(AssertionError, match=message):
        check_executor(broken)


# ======================================================================================
# planners


def _segment(a: np.ndarray, b: np.ndarray, resolution: float) -> np.ndarray:
    """(k, n) points from a to b (both included), at most ``resolution`` apart."""
    k = max(2, int(np.ceil(np.linalg.norm(b - a) / resolution)) + 1)
    return a + np.linspace(0.0, 1.0, k)[:, None] * (b - a)


class DetourPlanner(Planner):
    """Straight to a goal if free, else through one random via point (from ``rng``)."""

    name = "detour"

    def plan(self, problem: PlanningProblem, rng: np.random.Generator) -> PlanResult:
        start_time = time.perf_counter()

        def free(path: np.ndarray) -> bool:
            return all(problem.is_valid(q) for q in path)

        for _ in range(500):
            via = rng.uniform(problem.lower, problem.upper)
            for index, goal in enumerate(problem.goals):
                direct = _segment(problem.start, goal, problem.resolution)
                if free(direct):
                    return PlanResult(direct, index, time.perf_counter() - start_time)
                first = _segment(problem.start, via, problem.resolution)
                second = _segment(via, goal, problem.resolution)
                if free(first) and free(second):
                    path = np.vstack([first, second[1:]])
                    return PlanResult(path, index, time.perf_counter() - start_time)
            if time.perf_counter() - start_time > problem.time_limit:
                break
        return PlanResult(None, None, time.perf_counter() - start_time)


class ThroughWallPlanner(DetourPlanner):
    """Always the straight line to the last goal: through the wall."""

    name = "through-wall"

    def plan(self, problem: PlanningProblem, rng: np.random.Generator) -> PlanResult:
        goal = len(problem.goals) - 1
        return PlanResult(
            _segment(problem.start, problem.goals[goal], problem.resolution), goal, 0.0
        )


class SparsePlanner(DetourPlanner):
    """Finds the detour but returns only its corners."""

    name = "sparse"

    def plan(self, problem: PlanningProblem, rng: np.random.Generator) -> PlanResult:
        result = super().plan(problem, rng)
        if result.path is not None:
            result.path = result.path[[0, len(result.path) // 2, -1]]
        return result


class WrongGoalIndexPlanner(DetourPlanner):
    name = "wrong-goal"

    def plan(self, problem: PlanningProblem, rng: np.random.Generator) -> PlanResult:
        result = super().plan(problem, rng)
        if result.goal_index is not None:
            result.goal_index = 0  # goal 0 of the check's problem is inside the wall
        return result


def test_detour_planner_passes_check_planner() -> None:
    plugins.register("planners", "detour", DetourPlanner)
    try:
        check_planner(plugins.plugin_class("planners", "detour"))
    finally:
        plugins.unregister("planners", "detour")


def test_detour_problem_needs_a_detour() -> None:
    problem = detour_problem()
    line = _segment(problem.start, problem.goals[1], problem.resolution)
    assert not all(problem.is_valid(q) for q in line)
    assert not problem.is_valid(problem.goals[0]) and problem.is_valid(problem.goals[1])


@pytest.mark.parametrize(
    ("broken", "message"),
    [
        (ThroughWallPlanner, "is invalid"),
        (SparsePlanner, "interpolate the path"),
        (WrongGoalIndexPlanner, "not at goal 0"),
    ],
)
def test_broken_planner_fails_check(broken: type[Planner], message: str) -> None:
    with pytest.raises(AssertionError, match=message):
        check_planner(broken)


def test_planner_without_strict_config_fails_check() -> None:
    class Loose(BaseModel):
        step: float = 0.1

    class LoosePlanner(DetourPlanner):
        name = "loose"
        Config = Loose

    with pytest.raises(AssertionError, match="reject unknown keys"):
        check_planner(LoosePlanner)


# ======================================================================================
# tasks


class _PushConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")
    distance: float = 0.1


class PushTask(Task):
    name = "push"
    Config = _PushConfig
    parameters = ("r", "theta")

    def build_scene(self, world: Any, rng: np.random.Generator) -> dict[str, Any]:
        return {}

    def execute(
        self, world: Any, hand: Any, hand_state: Any, scene: dict[str, Any], p: np.ndarray
    ) -> None:
        return None

    def succeeded(self, world: Any, scene: dict[str, Any]) -> bool:
        return True


def test_task_check_passes_for_complete_task() -> None:
    check_task(PushTask)


def test_task_check_failures() -> None:
    class NoParameters(PushTask):
        name = "no-parameters"
        parameters = ()

    class Unfinished(Task):
        name = "unfinished"
        parameters = ("x",)

        def build_scene(self, world: Any, rng: np.random.Generator) -> dict[str, Any]:
            return {}

    class WrongArguments(PushTask):
        name = "wrong-arguments"

        def execute(self, world: Any, p: np.ndarray) -> None:  # type: ignore[override]
            return None

    class BadName(PushTask):
        name = "Push Task"

    with pytest.raises(AssertionError, match="non-empty tuple"):
        check_task(NoParameters)
    with pytest.raises(AssertionError, match="not implemented: execute, succeeded"):
        check_task(Unfinished)
    with pytest.raises(
        AssertionError, match=r"execute\(\) must accept \(world, hand, hand_state, scene, p\)"
    ):
        check_task(WrongArguments)
    with pytest.raises(AssertionError, match="name 'Push Task'"):
        check_task(BadName)


# ======================================================================================
# object sources


def _source(objects: Path, grasps: Path | None = None) -> type[ObjectSource]:
    class FolderSource(ObjectSource):
        name = "folder"

        def object_dirs(self) -> list[Path]:
            return [objects]

        def grasp_dirs(self) -> list[Path]:
            return [grasps] if grasps is not None else []

    return FolderSource


def test_object_source_check(tmp_path: Path) -> None:
    (tmp_path / "objects" / "box").mkdir(parents=True)
    (tmp_path / "objects" / "box" / "model.toml").write_text('schema_version = 1\nunits = "m"\n')
    (tmp_path / "grasps").mkdir()
    (tmp_path / "grasps" / "box.toml").write_text("schema_version = 1\n")
    check_object_source(_source(tmp_path / "objects", tmp_path / "grasps"))

    with pytest.raises(AssertionError, match="not a folder"):
        check_object_source(_source(tmp_path / "missing"))

    (tmp_path / "grasps" / "cup.toml").write_text("grasps = [\n")
    with pytest.raises(AssertionError, match="cup.toml is not readable TOML"):
        check_object_source(_source(tmp_path / "objects", tmp_path / "grasps"))

    (tmp_path / "objects" / "can").mkdir()
    (tmp_path / "objects" / "can" / "model.toml").write_text('units = "m"\n')
    with pytest.raises(AssertionError, match="can/model.toml has no integer schema_version"):
        check_object_source(_source(tmp_path / "objects"))
