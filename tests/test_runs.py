"""Run files: MCAP metadata, typed channels, Foxglove schemas, recovery after a crash."""

from __future__ import annotations

import json
import struct

import jsonschema
import numpy as np
import pytest
from mcap.exceptions import McapError
from mcap.reader import make_reader

from manipcli.errors import BadInput
from manipcli.runs import foxglove, schemas
from manipcli.runs.reader import read_run
from manipcli.runs.writer import RunWriter, run_file_name
from manipcli.transforms import T_from_xyz_rpy


def _write(path, n=40, chunk_size=2048, finish=True):
    w = RunWriter(
        path,
        command="test",
        argv=["manip", "test"],
        config={"seed": 4},
        seed=4,
        versions={"manip": "0.1.0"},
        chunk_size=chunk_size,
    )
    T = T_from_xyz_rpy([0.1, 0.2, 0.3], [0.1, 0.2, 0.3])
    for i in range(n):
        w.trial(i, {"value": i * 0.5, "pose": T[:3, 3]})
        w.write("/tf", "foxglove.FrameTransform", foxglove.frame_transform(T, "world", f"obj{i}"))
    w.write("/cloud", "foxglove.PointCloud", foxglove.point_cloud(np.ones((5, 3)), "world"))
    if finish:
        w.finish(0, {"n": n})
    return w


def test_name_has_timestamp_command_and_id():
    name = run_file_name("record-grasp")
    stamp, rest = name.split("-", 1)
    assert stamp.endswith("Z") and rest.startswith("record-grasp-") and name.endswith(".mcap")


def test_round_trip_metadata_and_trials(tmp_path):
    path = tmp_path / "run.mcap"
    _write(path)
    run = read_run(path)
    assert run.complete and run.exit_status == 0 and not run.truncated
    assert run.command == "test" and run.seed == 4 and run.config == {"seed": 4}
    assert run.summary == {"n": 40}
    assert run.trial_array("value").tolist() == [i * 0.5 for i in range(40)]
    assert run.topics()["/tf"] == 40


def test_stock_reader_opens_it_and_spatial_channels_validate(tmp_path):
    path = tmp_path / "run.mcap"
    _write(path)
    with open(path, "rb") as f:
        reader = make_reader(f)
        seen = 0
        for schema, channel, message in reader.iter_messages():
            assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
            jsonschema.validate(json.loads(message.data), json.loads(schema.data))
            if schema.name.startswith("foxglove."):
                # the schema in the file is Foxglove's published one
                assert json.loads(schema.data)["title"] == schema.name
                seen += 1
        assert seen == 41


def test_truncated_file_recovers_complete_chunks(tmp_path):
    path = tmp_path / "run.mcap"
    _write(path, n=200)
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    with pytest.raises((McapError, struct.error)), open(cut, "rb") as f:
        list(make_reader(f).iter_messages())
    run = read_run(cut)
    assert run.truncated and not run.complete
    got = run.trial_array("value")
    assert 0 < len(got) < 200
    # what was recovered is exactly the first trials, intact
    assert got.tolist() == [i * 0.5 for i in range(len(got))]


def test_killed_writer_keeps_flushed_trials(tmp_path):
    """A writer that never finishes (process killed) still leaves every trial written."""
    path = tmp_path / "run.mcap"
    w = _write(path, n=25, finish=False)
    w._file.flush()
    run = read_run(path)
    assert run.truncated and run.exit_status is None
    assert len(run.trials) == 25


def test_foreign_files_are_refused(tmp_path):
    text = tmp_path / "notes.mcap"
    text.write_text("hello")
    with pytest.raises(BadInput, match="not an MCAP file"):
        read_run(text)
    from mcap.writer import Writer

    other = tmp_path / "other.mcap"
    with open(other, "wb") as f:
        w = Writer(f)
        w.start()
        w.finish()
    with pytest.raises(BadInput, match="not a manip run"):
        read_run(other)


@pytest.mark.parametrize(
    "name", ["FrameTransform", "PoseInFrame", "SceneUpdate", "PointCloud", "Log"]
)
def test_builders_match_foxglove_schemas(name):
    T = T_from_xyz_rpy([1, 2, 3], [0.3, -0.2, 1.0])
    message = {
        "FrameTransform": lambda: foxglove.frame_transform(T, "world", "hand"),
        "PoseInFrame": lambda: foxglove.pose_in_frame(T, "world"),
        "SceneUpdate": lambda: foxglove.scene_update(
            [
                foxglove.scene_entity(
                    "e",
                    "world",
                    cubes=[foxglove.cube(T, [0.1, 0.2, 0.3], [1, 0, 0, 1])],
                    triangles=[foxglove.triangles(T, np.eye(3), np.array([[0, 1, 2]]), [0, 1, 0])],
                )
            ]
        ),
        "PointCloud": lambda: foxglove.point_cloud(
            np.random.default_rng(0).random((7, 3)), "world", rgba=np.ones((7, 4))
        ),
        "Log": lambda: foxglove.log("warning", "careful"),
    }[name]()
    jsonschema.validate(message, schemas.schema(f"foxglove.{name}"))


def test_pose_quaternion_is_converted_by_name():
    T = T_from_xyz_rpy([0, 0, 0], [0, 0, np.pi / 2])
    q = foxglove.pose(T)["orientation"]
    assert q["z"] == pytest.approx(np.sqrt(0.5)) and q["w"] == pytest.approx(np.sqrt(0.5))


def test_point_cloud_round_trip():
    pts = np.random.default_rng(1).random((11, 3)).astype(np.float32)
    msg = foxglove.point_cloud(pts, "world", rgba=np.zeros((11, 4)))
    assert np.array_equal(foxglove.decode_point_cloud(msg), pts)
