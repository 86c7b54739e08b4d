"""Shared fixtures: run the real `manip` command in a scratch working directory."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


class ManipResult:
    def __init__(self, proc: subprocess.CompletedProcess):
        self.returncode = proc.returncode
        self.stdout = proc.stdout
        self.stderr = proc.stderr

    def json(self) -> dict:
        return json.loads(self.stdout)

    def __repr__(self) -> str:
        return f"<manip exit {self.returncode}\nstdout: {self.stdout}\nstderr: {self.stderr}>"


@pytest.fixture
def manip(tmp_path: Path):
    """Call ``manip ARGS...`` in a fresh working directory; returns a ``ManipResult``."""

    def run(
        *args: str, cwd: Path | None = None, env: dict | None = None, timeout: float = 600
    ) -> ManipResult:
        full_env = {k: v for k, v in os.environ.items() if not k.startswith("MANIP_")}
        full_env.update(env or {})
        proc = subprocess.run(
            [sys.executable, "-m", "manipcli", *args],
            cwd=cwd or tmp_path,
            env=full_env,
            capture_output=True,
            text=True,
            timeout=timeout,
        )
        return ManipResult(proc)

    return run
