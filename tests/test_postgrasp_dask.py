"""`manip collect` on the dask executor gives the records of the local one, seed for seed.

One cheap end-to-end check (a local dask cluster of two workers, two trials): the task
trials of `--policy predicted`, which grasp from the bin, load the fitted models in each
worker process and run the task, so the grasp and the predictor are both covered.
"""

from __future__ import annotations

from analyse_helpers import cli, predicted_runs

from manipcli.runs.reader import read_run


def test_collect_task_on_dask_matches_local_for_the_same_seed(tmp_path_factory) -> None:
    work = predicted_runs(tmp_path_factory)  # has the models m/s and m/t
    records = {}
    for name, extra in (
        ("local", ["--workers", "1"]),
        ("dask", ["--executor", "dask", "--workers", "2"]),
    ):
        r = cli(
            "collect", "task", "--task", "drop", "--policy", "predicted",
            "--sensing-model", "m/s", "--task-model", "m/t", "--trials", "2", "--seed", "11",
            "--runs-dir", f"dask-check/{name}", *extra, "-q", cwd=work, timeout=900,
        )  # fmt: skip
        assert r.returncode == 0, (name, r.stderr)
        (path,) = (work / "dask-check" / name).glob("*.mcap")
        run = read_run(path)
        assert run.config["executor"]["name"] == ("dask" if name == "dask" else "local")
        records[name] = run.trials
    assert len(records["local"]) == 2
    assert records["dask"] == records["local"]
