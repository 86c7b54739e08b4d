"""The `manip` command itself: help, common options, JSON output, exits, run files."""

from __future__ import annotations

from manipcli.runs.reader import read_run


def test_help_lists_the_delivered_subcommands(manip):
    r = manip("--help")
    assert r.returncode == 0
    for name in (
        "model-object",
        "record-grasp",
        "precompute-wrt",
        "simulate-tactile",
        "analyse",
        "collect",
        "fit-sensing",
        "fit-task",
        "plugins",
        "config",
        "simulate-conveyor",
    ):
        assert name in r.stdout
    # nothing that is not delivered yet is advertised
    for name in ("not implemented",):
        assert name not in r.stdout


def test_plugins_lists_the_builtins_with_distribution_and_version(manip):
    r = manip("plugins", "--json")
    assert r.returncode == 0, r
    got = {(p["kind"], p["name"]): p for p in r.json()["plugins"]}
    for key in [
        ("hands", "parallel-jaw"),
        ("objects", "builtin"),
        ("executors", "local"),
        ("executors", "dask"),
        ("planners", "ompl"),
        ("planners", "arastar"),
    ]:
        assert key in got
        assert got[key]["distribution"] == "manip" and got[key]["version"]


def test_json_output_is_one_object_with_run_and_artifacts(manip, tmp_path):
    r = manip("config", "show", "--json", "--seed", "11")
    assert r.returncode == 0, r
    out = r.json()
    assert (tmp_path / out["run"]).exists() and out["artifacts"] == []
    assert out["config"]["seed"] == 11 and out["sources"]["seed"] == "option"
    run = read_run(tmp_path / out["run"])
    assert run.complete and run.exit_status == 0 and run.config["seed"] == 11
    assert run.command == "config-show" and "--seed" in run.argv


def test_common_options_reach_the_config_with_their_sources(manip, tmp_path):
    (tmp_path / "manip.toml").write_text("seed = 3\n[executor]\nworkers = 2\n")
    r = manip(
        "config",
        "show",
        "--json",
        "--set",
        "record_grasp.lift_height=0.2",
        "--runs-dir",
        "elsewhere",
        env={"MANIP_EXECUTOR__NAME": "dask"},
    )
    out = r.json()
    assert out["sources"]["seed"].startswith("file:") and out["config"]["seed"] == 3
    assert out["sources"]["executor.name"] == "env:MANIP_EXECUTOR__NAME"
    assert out["config"]["record_grasp"]["lift_height"] == 0.2
    assert out["run"].startswith("elsewhere/")


def test_config_from_a_run_file_is_reused(manip, tmp_path):
    first = manip(
        "config", "show", "--json", "--seed", "42", "--set", "sim.lateral_friction=0.5"
    ).json()
    again = manip("config", "show", "--json", "--config", first["run"]).json()
    assert again["config"]["seed"] == 42 and again["config"]["sim"]["lateral_friction"] == 0.5
    assert again["sources"]["seed"] == f"run:{first['run']}"


def test_bad_set_is_one_line_and_exit_2(manip, tmp_path):
    r = manip("config", "show", "--set", "executor.wrkers=2")
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "executor.workers" in lines[0] and "Traceback" not in r.stderr
    assert not (tmp_path / "runs").exists()  # nothing half-written


def test_unknown_command_and_option_are_one_line(manip):
    r = manip("model-objekt")
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0 and "model-object" in r.stderr
    r = manip("plugins", "--no-such-option")
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0 and "--help" in r.stderr


def test_json_error_keeps_stdout_machine_readable(manip):
    r = manip("config", "show", "--json", "--set", "seed=-3")
    assert r.returncode == 2
    out = r.json()
    assert out["ok"] is False and "seed" in out["error"] and out["artifacts"] == []
