"""Figures of the spine: CLI start-up, object modelling, run-file throughput."""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks import figure

REPO = Path(__file__).resolve().parents[1]


def _manip() -> list[str]:
    exe = shutil.which("manip")
    return [exe] if exe else [sys.executable, "-m", "manipcli"]


@figure("help_wall", "s", repeat=7)
def help_wall() -> float:
    """Wall time of `manip --help` (target: under 0.3 s)."""
    t = time.perf_counter()
    subprocess.run([*_manip(), "--help"], check=True, capture_output=True)
    return time.perf_counter() - t


@figure("model_object_drill", "s", repeat=3)
def model_object_drill() -> float:
    """Time to model the built-in drill from its composite source (build_model)."""
    from manipcli.config import ModelObjectConfig
    from manipcli.objects.build import build_model

    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        build_model(
            "drill",
            composite_file=REPO / "objects" / "drill" / "source.toml",
            out_root=Path(tmp),
            config=ModelObjectConfig(),
        )
        return time.perf_counter() - t


N_TRIALS = 2000


def _write_run(path: Path) -> int:
    from manipcli.runs import foxglove
    from manipcli.runs.writer import RunWriter

    rng = np.random.default_rng(0)
    w = RunWriter(path, command="bench", argv=[], config={}, seed=0, versions={"manip": "bench"})
    T = np.eye(4)
    for i in range(N_TRIALS):
        w.trial(i, {"true_pose": rng.random(3), "success": bool(i % 2), "reason": None})
        T[:3, 3] = rng.random(3)
        w.write("/tf", "foxglove.FrameTransform", foxglove.frame_transform(T, "world", "object"))
    w.finish(0, {})
    return 2 * N_TRIALS


@figure("run_write_rate", "messages/s", repeat=3)
def run_write_rate() -> float:
    """Messages per second written to a run file (trial records flushed one by one + transforms)."""
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        n = _write_run(Path(tmp) / "r.mcap")
        return n / (time.perf_counter() - t)


@figure("run_read_rate", "messages/s", repeat=3)
def run_read_rate() -> float:
    """Messages per second read back into Python objects by manip's recovering reader."""
    from manipcli.runs.reader import read_run

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "r.mcap"
        n = _write_run(path)
        t = time.perf_counter()
        run = read_run(path)
        assert len(run.trials) == N_TRIALS
        return n / (time.perf_counter() - t)
