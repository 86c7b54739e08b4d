"""manip analyse --export: ROS 2 and ROS 1 bags that rosbags reads back and converts."""

from __future__ import annotations

import base64
import json
from pathlib import Path

import numpy as np
import pytest
from analyse_helpers import spatial_run
from cli_helpers import assert_bad_input
from rosbags.convert import convert
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from manipcli.analysis import export as ex
from manipcli.runs.reader import read_run


def read_bag(path: Path) -> dict[str, list]:
    """topic → [(timestamp, msgtype, message)] read with rosbags' own reader."""
    out: dict[str, list] = {}
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        for conn, stamp, raw in reader.messages():
            out.setdefault(conn.topic, []).append(
                (stamp, conn.msgtype, reader.deserialize(raw, conn.msgtype))
            )
    return out


def counts(bag: dict[str, list]) -> dict[str, int]:
    return {topic: len(v) for topic, v in bag.items()}


@pytest.fixture(scope="module")
def spatial(tmp_path_factory) -> Path:
    return spatial_run(tmp_path_factory.mktemp("spatial"))


@pytest.mark.parametrize("fmt, name", [("rosbag2", "bag2"), ("rosbag1", "run.bag")])
def test_bag_reads_back_with_every_message_and_type(spatial, tmp_path, fmt, name):
    run = read_run(spatial)
    written = ex.export(run, fmt, tmp_path / name)
    bag = read_bag(tmp_path / name)
    expected = {**run.topics(), ex.RUN_TOPIC: 1}
    assert counts(bag) == expected == written
    types = {topic: items[0][1] for topic, items in bag.items()}
    assert types == {
        "/manip/run": "std_msgs/msg/String",
        "/manip/trials": "std_msgs/msg/String",
        "/manip/log": "std_msgs/msg/String",
        "/tf": "tf2_msgs/msg/TFMessage",
        "/tf_many": "tf2_msgs/msg/TFMessage",
        "/grasp/pose": "geometry_msgs/msg/PoseStamped",
        "/grasp/poses": "geometry_msgs/msg/PoseArray",
        "/arm/joints": "sensor_msgs/msg/JointState",
        "/camera/points": "sensor_msgs/msg/PointCloud2",
        "/scene": "visualization_msgs/msg/MarkerArray",
    }
    # log times are the bag's timestamps, in order
    for topic in run.topics():
        assert [s for s, _, _ in bag[topic]] == [m.log_time_ns for m in run.iter_topic(topic)]
    # content survives: transforms, poses, joints, clouds, markers and trial JSON
    for (_, _, tf), m in zip(bag["/tf"], run.iter_topic("/tf"), strict=True):
        t = tf.transforms[0]
        assert t.child_frame_id == m.data["child_frame_id"]
        assert t.header.frame_id == m.data["parent_frame_id"]
        assert t.header.stamp.sec == m.data["timestamp"]["sec"]
        assert t.header.stamp.nanosec == m.data["timestamp"]["nsec"]
        assert t.transform.rotation.w == pytest.approx(m.data["rotation"]["w"])
        assert t.transform.translation.x == pytest.approx(m.data["translation"]["x"])
    assert len(bag["/tf_many"][0][2].transforms) == 2
    _, _, joints = bag["/arm/joints"][0]
    first = next(run.iter_topic("/arm/joints")).data["joints"]
    assert list(joints.name) == [j["name"] for j in first]
    assert np.allclose(joints.position, [j["position"] for j in first])
    for (_, _, cloud), m in zip(
        bag["/camera/points"], run.iter_topic("/camera/points"), strict=True
    ):
        assert cloud.width == 50 and cloud.point_step == m.data["point_stride"]
        assert bytes(cloud.data) == base64.b64decode(m.data["data"])
        xyz = np.frombuffer(bytes(cloud.data), np.uint8).reshape(50, -1)[:, :12].copy()
        assert np.allclose(xyz.view(np.float32).reshape(50, 3), ex.np.asarray(_points(m.data)))
    _, _, markers = bag["/scene"][0]
    assert [mk.type for mk in markers.markers] == [1, 2, 11]  # cube, sphere, triangle list
    assert len(markers.markers[2].points) == 3
    records = [json.loads(msg.data) for _, _, msg in bag["/manip/trials"]]
    assert records == [m.data for m in run.iter_topic("/manip/trials")]
    meta = json.loads(bag["/manip/run"][0][2].data)
    assert meta["argv"] == run.argv and meta["versions"] == run.versions


def _points(message: dict) -> np.ndarray:
    from manipcli.runs.foxglove import decode_point_cloud

    return decode_point_cloud(message)


def test_bags_convert_between_ros1_and_ros2(spatial, tmp_path):
    run = read_run(spatial)
    expected = {**run.topics(), ex.RUN_TOPIC: 1}
    ex.export(run, "rosbag1", tmp_path / "a.bag")
    ex.export(run, "rosbag2", tmp_path / "b")
    none: list = []
    convert(
        [tmp_path / "a.bag"],
        tmp_path / "a2",
        "sqlite3",
        8,
        None,
        "file",
        None,
        None,
        none,
        none,
        none,
        none,
    )
    convert(
        [tmp_path / "b"],
        tmp_path / "b1.bag",
        "sqlite3",
        8,
        None,
        "file",
        ex.typestore("rosbag1"),
        None,
        none,
        none,
        none,
        none,
    )
    for path in (tmp_path / "a2", tmp_path / "b1.bag"):
        assert counts(read_bag(path)) == expected


def test_cli_exports_one_run_or_several(manip, spatial, tmp_path):
    r = manip(
        "analyse", str(spatial), "--export", "rosbag2", "--out", "one", "--json", cwd=tmp_path
    )
    assert r.returncode == 0, r
    assert counts(read_bag(tmp_path / "one")) == {**read_run(spatial).topics(), ex.RUN_TOPIC: 1}
    # several runs: one bag each in the --out folder
    runs = [spatial, spatial_run(tmp_path / "more", seed=1)]
    r = manip(
        "analyse", *map(str, runs), "--export", "rosbag1", "--out", "bags", "--json", cwd=tmp_path
    )
    assert r.returncode == 0, r
    assert sorted(p.name for p in (tmp_path / "bags").iterdir()) == sorted(
        f"{p.stem}.bag" for p in runs
    )
    assert sorted(r.json()["exports"]) == sorted(f"bags/{p.stem}.bag" for p in runs)


def test_export_is_atomic(spatial, tmp_path, monkeypatch, manip):
    run = read_run(spatial)
    target = tmp_path / "out"
    target.mkdir()
    (target / "keep.txt").write_text("mine")
    r = manip("analyse", str(spatial), "--export", "rosbag2", "--out", str(target), cwd=tmp_path)
    assert_bad_input(r, "already exists")
    assert [p.name for p in target.iterdir()] == ["keep.txt"]

    real_build = ex.build
    calls = []

    def failing(store, msgtype, values=None):
        calls.append(msgtype)
        if len(calls) == 5:
            raise RuntimeError("disk full")
        return real_build(store, msgtype, values)

    monkeypatch.setattr(ex, "build", failing)
    for fmt, name in (("rosbag2", "b2"), ("rosbag1", "b1.bag")):
        calls.clear()
        with pytest.raises(RuntimeError):
            ex.export(run, fmt, tmp_path / name)
        assert not (tmp_path / name).exists()
    # no temporary folder is left behind either
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "runs"]


def test_unknown_format_and_missing_out(manip, spatial, tmp_path):
    assert_bad_input(
        manip("analyse", str(spatial), "--export", "rosbag3", "--out", "x", cwd=tmp_path), "rosbag3"
    )
    assert_bad_input(manip("analyse", str(spatial), "--export", "rosbag2", cwd=tmp_path), "--out")


@pytest.mark.parametrize("fmt", ["rosbag2", "rosbag1"])
def test_every_scene_primitive_becomes_a_marker(fmt):
    from manipcli.runs import foxglove

    entity = foxglove.scene_entity("e", "world")
    entity["arrows"] = [
        {"pose": foxglove.pose(np.eye(4)), "shaft_length": 0.1, "head_length": 0.02}
    ]
    entity["cylinders"] = [{"pose": foxglove.pose(np.eye(4)), "size": {"x": 1, "y": 1, "z": 2}}]
    entity["texts"] = [{"pose": foxglove.pose(np.eye(4)), "text": "hi", "font_size": 0.05}]
    square = [{"x": 0, "y": 0, "z": 0}, {"x": 1, "y": 0, "z": 0}, {"x": 1, "y": 1, "z": 0}]
    entity["lines"] = [{"type": 1, "pose": foxglove.pose(np.eye(4)), "points": square}]
    update = foxglove.scene_update([entity], deletions=[{"type": 1, "id": ""}])
    fields = ex.to_ros("foxglove.SceneUpdate", update)
    store = ex.typestore(fmt)
    msg = ex.build(store, "visualization_msgs/msg/MarkerArray", fields)
    serialize = store.serialize_cdr if fmt == "rosbag2" else store.serialize_ros1
    deserialize = store.deserialize_cdr if fmt == "rosbag2" else store.deserialize_ros1
    back = deserialize(serialize(msg, msg.__msgtype__), msg.__msgtype__)
    kinds = [(m.action, m.type) for m in back.markers]
    assert kinds == [
        (3, 0),
        (0, 0),
        (0, 3),
        (0, 9),
        (0, 4),
    ]  # deleteall, arrow, cylinder, text, strip
    assert back.markers[3].text == "hi" and back.markers[2].scale.z == 2
    assert len(back.markers[4].points) == 4  # the loop is closed
    assert back.markers[1].scale.x == pytest.approx(0.12)


def test_truncated_run_exports_what_was_recovered(spatial, tmp_path):
    data = spatial.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.7)])
    run = read_run(cut)
    assert run.truncated and run.messages
    ex.export(run, "rosbag2", tmp_path / "bag")
    assert counts(read_bag(tmp_path / "bag")) == {**run.topics(), ex.RUN_TOPIC: 1}
    assert json.loads(read_bag(tmp_path / "bag")[ex.RUN_TOPIC][0][2].data)["truncated"] is True


def test_ros1_types_carry_ros_md5sums(spatial, tmp_path):
    """ROS 1 tools match types by md5: TFMessage (added by manip) must hash as ROS's own."""
    from rosbags.rosbag1 import Reader

    ex.export(read_run(spatial), "rosbag1", tmp_path / "run.bag")
    with Reader(tmp_path / "run.bag") as reader:
        md5 = {c.topic: c.digest for c in reader.connections}
    assert md5["/tf"] == "94810edda583a504dfda3829e70d7eec"  # tf2_msgs/TFMessage
    assert md5["/manip/trials"] == "992ce8a1687cec8c8bd883ec73ca41d1"  # std_msgs/String
