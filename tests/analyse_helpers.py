"""Runs for the analyse tests: real ones made by the CLI, synthetic ones by RunWriter.

Real runs are made once per test session (they take seconds) and shared by the analyse
test files; synthetic runs stand in for the commands other branches are adding
(simulate-tactile, simulate-conveyor), written with the same builders those use.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

from manipcli.runs import foxglove
from manipcli.runs.writer import RunWriter, run_file_name
from manipcli.transforms import T_from_xyz_rpy, T_planar

REPO = Path(__file__).resolve().parents[1]
JS = Path(__file__).resolve().parent / "js"

REAL_COMMANDS = [
    ["model-object", "teabox", "--composite", str(REPO / "objects" / "box" / "source.toml")],
    [
        "record-grasp",
        "box",
        "--hand",
        "parallel-jaw",
        "--sample",
        "4",
        "--verify",
        "--seed",
        "1",
        "--workers",
        "1",
    ],
    [
        "record-grasp",
        "box",
        "--hand",
        "barrett",
        "--sample",
        "4",
        "--verify",
        "--seed",
        "1",
        "--workers",
        "1",
    ],
    ["precompute-wrt", "box", "--hand", "barrett", "--grid", "3x3x3"],
]
_REAL: dict[str, Path] = {}


def cli(*args: str, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if not k.startswith("MANIP_")}
    return subprocess.run(
        [sys.executable, "-m", "manipcli", *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def real_runs(tmp_path_factory) -> Path:
    """A folder whose ``runs/`` holds one real run of every command that writes trials."""
    if "dir" not in _REAL:
        work = tmp_path_factory.mktemp("real-runs")
        for args in REAL_COMMANDS:
            r = cli(*args, "-q", cwd=work)
            assert r.returncode == 0, (args, r.stderr)
        _REAL["dir"] = work
    return _REAL["dir"]


def writer(folder: Path, command: str, argv: list[str], config: dict, seed: int = 0) -> RunWriter:
    return RunWriter(
        folder / run_file_name(command),
        command=command,
        argv=["manip", command, *argv],
        config=config,
        seed=seed,
        versions={"manip": "0.1.0"},
        chunk_size=4096,
    )


def belief_update(trial: int, step: int, rng: np.random.Generator) -> dict:
    """A belief snapshot as simulate-tactile writes it: one sphere per likely pose cell."""
    centre = rng.normal(0, 0.02, 2) / (step + 1)
    spheres = [
        foxglove.sphere(
            T_planar(*(centre + rng.normal(0, 0.01 / (step + 1), 2)), 0.0),
            0.004,
            (0.2, 0.3, 0.9, float(rng.uniform(0.2, 1.0))),
        )
        for _ in range(30)
    ]
    entity = foxglove.scene_entity(
        f"trial/{trial}/belief",
        "world",
        spheres=spheres,
        metadata={"trial": str(trial), "step": str(step)},
    )
    return foxglove.scene_update([entity])


def tactile_run(
    folder: Path,
    strategy: str,
    outcomes: list[bool],
    seed: int = 0,
    target: float = 0.9,
    *,
    obj: str = "drill",
    uncertainty: str = "high",
    depth: int | None = None,
    actions: list[int] | None = None,
    trials: int | None = None,
    extra_argv: tuple[str, ...] = (),
) -> Path:
    """A simulate-tactile-like run: trials with success, actions, selection times, beliefs.

    ``depth``: the strategy's lookahead depth (its ``strategy_config``, as rrg-info has);
    ``actions``: each trial's number of actions (default: drawn, 1 for open-loop);
    ``extra_argv``: more options on its recorded command line."""
    rng = np.random.default_rng(seed)
    config = {
        "seed": seed,
        "tactile": {
            "grid": "9x9x5",
            "simulate": {"target_success": target, **({"trials": trials} if trials else {})},
        },
        "runs": {"dir": "runs"},
    }
    argv = ["--object", obj, "--strategy", strategy, "--uncertainty", uncertainty, *extra_argv]
    w = writer(folder, "simulate-tactile", argv, config, seed)
    t = 1_800_000_000_000_000_000
    for i, ok in enumerate(outcomes):
        n = int(rng.integers(1, 6)) if strategy != "open-loop" else 1
        if actions is not None:
            n = actions[i]
        for step in range(n):
            t += 50_000_000
            w.write("/tactile/belief", "foxglove.SceneUpdate", belief_update(i, step, rng), t)
        record = {
            "object": obj,
            "strategy": strategy,
            **({"strategy_config": {"depth": depth}} if depth is not None else {}),
            "uncertainty": uncertainty,
            "success": ok,
            "failure": None if ok else str(rng.choice(["outside goal region", "dropped"])),
            "n_actions": n,
            "selection_ms": [float(x) for x in rng.gamma(2.0, 5.0, n)],
            "true_pose": {"x": float(rng.normal()), "y": 0.0},
        }
        w.trial(i, record)
    w.finish(0, {"trials": len(outcomes), "successes": int(sum(outcomes))})
    return w.path


def spatial_run(folder: Path, seed: int = 0) -> Path:
    """A run with a message of every spatial schema manip writes (conveyor-like)."""
    rng = np.random.default_rng(seed)
    w = writer(
        folder, "simulate-conveyor", ["--mode", "dynamic", "--picks", "3"], {"seed": seed}, seed
    )
    t = 1_800_000_000_000_000_000
    for i in range(3):
        t += 100_000_000
        T = T_from_xyz_rpy(rng.normal(0, 0.1, 3), rng.normal(0, 0.5, 3))
        w.write(
            "/tf", "foxglove.FrameTransform", foxglove.frame_transform(T, "world", "camera", t), t
        )
        w.write(
            "/tf_many",
            "foxglove.FrameTransforms",
            {
                "transforms": [
                    foxglove.frame_transform(T, "world", f"track{k}", t) for k in range(2)
                ]
            },
            t,
        )
        w.write("/grasp/pose", "foxglove.PoseInFrame", foxglove.pose_in_frame(T, "world", t), t)
        w.write(
            "/grasp/poses",
            "foxglove.PosesInFrame",
            {
                "timestamp": foxglove.timestamp(t),
                "frame_id": "world",
                "poses": [foxglove.pose(T)] * 2,
            },
            t,
        )
        w.write(
            "/arm/joints",
            "foxglove.JointStates",
            {
                "timestamp": foxglove.timestamp(t),
                "joints": [{"name": f"j{k}", "position": float(rng.normal())} for k in range(6)],
            },
            t,
        )
        pts = rng.normal(0, 0.2, (50, 3))
        rgba = rng.uniform(0, 1, (50, 4)) if i % 2 else None
        w.write(
            "/camera/points", "foxglove.PointCloud", foxglove.point_cloud(pts, "camera", rgba, t), t
        )
        w.write(
            "/scene",
            "foxglove.SceneUpdate",
            foxglove.scene_update(
                [
                    foxglove.scene_entity(
                        f"obj{i}",
                        "world",
                        cubes=[foxglove.cube(T, (0.1, 0.05, 0.02), (1, 0, 0, 1))],
                        spheres=[foxglove.sphere(T, 0.02, (0, 1, 0, 1))],
                        triangles=[
                            foxglove.triangles(
                                np.eye(4), np.eye(3), np.array([[0, 1, 2]]), (0, 0, 1)
                            )
                        ],
                        ns=t,
                    )
                ]
            ),
            t,
        )
        w.write("/manip/log", "foxglove.Log", foxglove.log("warning", f"pick {i}", ns=t), t)
        w.trial(
            i,
            {
                "object": "mug",
                "success": bool(i != 1),
                "failure": None if i != 1 else "no plan in time",
                "perception_ms": float(rng.uniform(20, 60)),
                "planning_ms": float(rng.uniform(100, 250)),
            },
        )
    w.finish(0, {"picks": 3})
    return w.path


def node_reader() -> Path | None:
    """The @mcap/core reader script, installed from tests/js with ``npm ci`` into a cache.

    None when node or npm is missing. The install is keyed by the hash of the JS files,
    so a changed lock file installs afresh; it is made in a temporary folder and renamed,
    so an interrupted install is never used.
    """
    node, npm = shutil.which("node"), shutil.which("npm")
    if not node or not npm:
        return None
    files = ["package.json", "package-lock.json", "read_run.cjs"]
    key = hashlib.sha256(b"".join((JS / f).read_bytes() for f in files)).hexdigest()[:16]
    root = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "manip-tests"
    target = root / f"js-{key}"
    if not (target / "node_modules" / "@mcap" / "core").is_dir():
        root.mkdir(parents=True, exist_ok=True)
        tmp = root / f".js-{key}-{os.getpid()}"
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir()
        for f in files:
            shutil.copy(JS / f, tmp / f)
        subprocess.run(
            [npm, "ci", "--no-audit", "--no-fund", "--ignore-scripts", "--loglevel=error"],
            cwd=tmp,
            check=True,
            capture_output=True,
            timeout=600,
        )
        try:
            os.replace(tmp, target)
        except OSError:  # another session installed it meanwhile
            shutil.rmtree(tmp, ignore_errors=True)
    return target / "read_run.cjs"


# -- post-grasp: real predicted runs ---------------------------------------------------------

PREDICTED_TRIALS = 4
_PREDICTED: dict[str, Path] = {}
FAST_FITS = ["--set", "fit.gp_optimise=40", "--set", "fit.task_gp_optimise=60"]


def predicted_runs(tmp_path_factory) -> Path:
    """A folder whose ``runs/`` holds real fit-sensing, fit-task and ``collect task
    --policy predicted`` runs (``PREDICTED_TRIALS`` drop trials; the models are fitted on
    synthetic collect runs, small and coarse, as in test_postgrasp_sim_predicted)."""
    if "dir" not in _PREDICTED:
        from manipcli.postgrasp import synthetic as syn

        work = tmp_path_factory.mktemp("predicted-runs")
        rng = np.random.default_rng(8)
        syn.write_run(work / "g.mcap", "collect-grasps", syn.grasp_records(160, rng))
        syn.write_run(work / "t.mcap", "collect-task", syn.task_records(120, rng, task="drop"))
        steps = [
            ["fit-sensing", "g.mcap", "--out", "m/s", "--grid", "21x20", *FAST_FITS],
            ["fit-task", "t.mcap", "--task", "drop", "--out", "m/t", *FAST_FITS],
            ["collect", "task", "--task", "drop", "--policy", "predicted",
             "--sensing-model", "m/s", "--task-model", "m/t",
             "--trials", str(PREDICTED_TRIALS), "--workers", "1"],
        ]  # fmt: skip
        for args in steps:
            r = cli(*args, "-q", cwd=work, timeout=900)
            assert r.returncode == 0, (args, r.stderr)
        _PREDICTED["dir"] = work
    return _PREDICTED["dir"]
