"""Run files checked by readers manip did not write: @mcap/core in Node.js, Foxglove's schemas.

Every kind of run is checked: the real ones the CLI makes today (model-object,
record-grasp, precompute-wrt, analyse itself) and synthetic stand-ins for the kinds
other branches are adding, written with the same builders (beliefs as SceneUpdates,
point clouds, transforms, joint states, poses).
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import jsonschema
import pytest
from analyse_helpers import cli, node_reader, real_runs, spatial_run, tactile_run
from mcap.reader import make_reader

from manipcli.runs import schemas
from manipcli.runs.reader import read_run


@pytest.fixture(scope="module")
def run_files(tmp_path_factory) -> list[Path]:
    real = real_runs(tmp_path_factory)
    r = cli("analyse", "runs", "-q", cwd=real)  # analyse's own run file is a run too
    assert r.returncode == 0, r.stderr
    synthetic = tmp_path_factory.mktemp("synthetic")
    files = sorted((real / "runs").glob("*.mcap"))
    files += [tactile_run(synthetic, "rrg-info", [True, False, True]), spatial_run(synthetic)]
    commands = {read_run(p).command for p in files}
    assert {"model-object", "record-grasp", "precompute-wrt", "analyse"} <= commands
    return files


def test_node_mcap_core_reads_every_run(run_files):
    script = node_reader()
    if script is None:
        pytest.skip("node and npm are not installed")
    for path in run_files:
        proc = subprocess.run(
            ["node", str(script), str(path)], capture_output=True, text=True, timeout=120
        )
        assert proc.returncode == 0, proc.stderr
        assert proc.stderr == "", proc.stderr  # the file ends with its footer
        seen = json.loads(proc.stdout)
        run = read_run(path)
        assert seen["profile"] == "manip" and seen["footer"] and seen["messages_valid_json"]
        assert seen["topics"] == run.topics()
        assert seen["schemas"] == {m.topic: m.schema for m in run.messages}
        assert {"manip.run", "manip.inputs", "manip.run.end"} <= set(seen["metadata"])
        head = seen["metadata"]["manip.run"]
        assert json.loads(head["argv"]) == run.argv and head["command"] == run.command
        assert int(seen["metadata"]["manip.run.end"]["trials"]) == len(run.trials)


def test_every_spatial_channel_validates_against_foxglove_schemas(run_files):
    checked: dict[str, int] = {}
    for path in run_files:
        with open(path, "rb") as f:
            for schema, channel, message in make_reader(f).iter_messages():
                assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
                published = json.loads(schema.data)
                if schema.name.startswith("foxglove."):
                    # the schema in the file is exactly the vendored published one
                    assert schema.data == schemas.schema_bytes(schema.name)
                    assert published["title"] == schema.name
                    checked[schema.name] = checked.get(schema.name, 0) + 1
                jsonschema.validate(json.loads(message.data), published)
    assert set(checked) == {
        "foxglove.FrameTransform",
        "foxglove.FrameTransforms",
        "foxglove.PoseInFrame",
        "foxglove.PosesInFrame",
        "foxglove.JointStates",
        "foxglove.PointCloud",
        "foxglove.SceneUpdate",
        "foxglove.Log",
    }
