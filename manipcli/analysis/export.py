"""Export a run to a ROS 2 bag (folder) or a ROS 1 bag (file) with the rosbags package.

Each channel keeps its topic; messages keep their log times as bag timestamps, and
header stamps come from the Foxglove timestamps. Types:

| run schema | ROS type |
| --- | --- |
| ``foxglove.FrameTransform`` / ``FrameTransforms`` | ``tf2_msgs/TFMessage`` |
| ``foxglove.PoseInFrame`` | ``geometry_msgs/PoseStamped`` |
| ``foxglove.PosesInFrame`` | ``geometry_msgs/PoseArray`` |
| ``foxglove.JointStates`` | ``sensor_msgs/JointState`` |
| ``foxglove.PointCloud`` | ``sensor_msgs/PointCloud2`` |
| ``foxglove.SceneUpdate`` | ``visualization_msgs/MarkerArray`` |
| anything else (trial records, logs, models) | ``std_msgs/String`` holding the JSON |

One more topic, ``/manip/run``, holds the run's metadata (command line, config,
versions) as JSON in a ``std_msgs/String``. The bag appears whole or not at all: it is
written under a temporary name beside the target and renamed when complete.
"""

from __future__ import annotations

import base64
import json
import os
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from manipcli.errors import BadInput

FORMATS = ("rosbag2", "rosbag1")
RUN_TOPIC = "/manip/run"

ROS_TYPES = {
    "foxglove.FrameTransform": "tf2_msgs/msg/TFMessage",
    "foxglove.FrameTransforms": "tf2_msgs/msg/TFMessage",
    "foxglove.PoseInFrame": "geometry_msgs/msg/PoseStamped",
    "foxglove.PosesInFrame": "geometry_msgs/msg/PoseArray",
    "foxglove.JointStates": "sensor_msgs/msg/JointState",
    "foxglove.PointCloud": "sensor_msgs/msg/PointCloud2",
    "foxglove.SceneUpdate": "visualization_msgs/msg/MarkerArray",
}
STRING = "std_msgs/msg/String"

# foxglove.NumericType → sensor_msgs/PointField datatype, and numpy dtypes
_FOX_TO_ROS_FIELD = {1: 2, 2: 1, 3: 4, 4: 3, 5: 6, 6: 5, 7: 7, 8: 8}
_BASE_DTYPES = {
    "bool": np.bool_,
    "byte": np.uint8,
    "char": np.uint8,
    "int8": np.int8,
    "uint8": np.uint8,
    "int16": np.int16,
    "uint16": np.uint16,
    "int32": np.int32,
    "uint32": np.uint32,
    "int64": np.int64,
    "uint64": np.uint64,
    "float32": np.float32,
    "float64": np.float64,
}


def ros_type(schema: str) -> str:
    """The ROS message type a run channel of ``schema`` is exported as."""
    return ROS_TYPES.get(schema, STRING)


# -- building typed messages from plain dicts ------------------------------------------------


def build(typestore, msgtype: str, values: dict[str, Any] | None = None):
    """An instance of ``msgtype`` from nested dicts; absent fields get zero values.

    Works from the typestore's field definitions, so the same dict builds the ROS 1
    and the ROS 2 variant of a type (a ROS 1 header's ``seq``, a ROS 2 marker's
    texture fields are simply left at zero).
    """
    values = values or {}
    _, fields = typestore.fielddefs[msgtype]
    kwargs = {}
    for name, (node, detail) in fields:
        kwargs[name] = _value(typestore, node, detail, values.get(name))
    return typestore.types[msgtype](**kwargs)


def _value(typestore, node, detail, given):
    kind = int(node)
    if kind == 1:  # base type
        base = detail[0]
        if base == "string":
            return "" if given is None else str(given)
        if base == "bool":
            return bool(given) if given is not None else False
        if base.startswith("float"):
            return float(given) if given is not None else 0.0
        return int(given) if given is not None else 0
    if kind == 2:  # nested message
        return build(typestore, detail, given or {})
    (sub_node, sub_detail), length = detail
    items = [] if given is None else given
    if int(sub_node) == 1 and sub_detail[0] != "string":
        dtype = _BASE_DTYPES[sub_detail[0]]
        arr = (
            np.asarray(items, dtype=dtype)
            if not isinstance(items, np.ndarray)
            else items.astype(dtype)
        )
        if kind == 3 and arr.size != length:  # fixed-size array
            arr = np.zeros(length, dtype=dtype) if arr.size == 0 else np.resize(arr, length)
        return arr
    out = [_value(typestore, sub_node, sub_detail, item) for item in items]
    if kind == 3 and len(out) < length:
        out += [_value(typestore, sub_node, sub_detail, None) for _ in range(length - len(out))]
    return out


def _stamp(ts: dict | None) -> dict:
    ts = ts or {}
    return {"sec": int(ts.get("sec", 0)), "nanosec": int(ts.get("nsec", 0))}


def _header(msg: dict, frame_key: str = "frame_id") -> dict:
    return {"stamp": _stamp(msg.get("timestamp")), "frame_id": str(msg.get(frame_key, ""))}


def _pose(p: dict | None) -> dict:
    p = p or {}
    q = p.get("orientation", {"w": 1.0})
    return {"position": dict(p.get("position", {})), "orientation": dict(q)}


def _transform(ft: dict) -> dict:
    return {
        "header": _header(ft, "parent_frame_id"),
        "child_frame_id": ft.get("child_frame_id", ""),
        "transform": {
            "translation": dict(ft.get("translation", {})),
            "rotation": dict(ft.get("rotation", {"w": 1.0})),
        },
    }


def _point_cloud(msg: dict) -> dict:
    data = np.frombuffer(base64.b64decode(msg.get("data", "")), dtype=np.uint8)
    stride = int(msg.get("point_stride", 0)) or 1
    n = data.size // stride
    fields = msg.get("fields", [])
    pose = msg.get("pose")
    offsets = {f["name"]: (int(f["offset"]), int(f["type"])) for f in fields}
    if (
        pose
        and all(offsets.get(a, (0, 0))[1] == 7 for a in "xyz")
        and {"x", "y", "z"} <= set(offsets)
    ):
        # PointCloud2 has no pose: express the points in the header frame instead
        from manipcli.transforms import T_from_pq

        p, q = pose["position"], pose["orientation"]
        T = T_from_pq([p["x"], p["y"], p["z"]], [q["w"], q["x"], q["y"], q["z"]])
        if not np.allclose(T, np.eye(4)):
            rows = data[: n * stride].reshape(n, stride).copy()
            xyz = np.stack(
                [
                    rows[:, offsets[a][0] : offsets[a][0] + 4].copy().view(np.float32)[:, 0]
                    for a in "xyz"
                ],
                1,
            ).astype(float)
            moved = (xyz @ T[:3, :3].T + T[:3, 3]).astype(np.float32)
            for k, a in enumerate("xyz"):
                rows[:, offsets[a][0] : offsets[a][0] + 4] = moved[:, k : k + 1].view(np.uint8)
            data = rows.reshape(-1)
    return {
        "header": _header(msg),
        "height": 1,
        "width": n,
        "fields": [
            {
                "name": f["name"],
                "offset": int(f["offset"]),
                "datatype": _FOX_TO_ROS_FIELD.get(int(f["type"]), 7),
                "count": 1,
            }
            for f in fields
        ],
        "is_bigendian": False,
        "point_step": stride,
        "row_step": stride * n,
        "data": data[: n * stride],
        "is_dense": True,
    }


_MARKER = {
    "arrows": 0,
    "cubes": 1,
    "spheres": 2,
    "cylinders": 3,
    "texts": 9,
    "models": 10,
    "triangles": 11,
}


def _markers(update: dict) -> list[dict]:
    markers: list[dict] = []
    for deletion in update.get("deletions", []) or []:
        header = {"stamp": _stamp(deletion.get("timestamp"))}
        if int(deletion.get("type", 0)) == 1:
            markers.append({"header": header, "action": 3})
        else:
            markers.append({"header": header, "ns": deletion.get("id", ""), "action": 3})
    for e in update.get("entities", []) or []:
        header = _header(e)
        common = {
            "header": header,
            "ns": e.get("id", ""),
            "lifetime": _stamp(e.get("lifetime")),
            "frame_locked": bool(e.get("frame_locked", False)),
            "action": 0,
        }
        i = 0
        for key, mtype in _MARKER.items():
            for prim in e.get(key, []) or []:
                m = dict(common, id=i, type=mtype, pose=_pose(prim.get("pose")))
                i += 1
                if key in ("cubes", "spheres"):
                    m["scale"] = dict(prim.get("size", {}))
                elif key == "cylinders":
                    s = prim.get("size", {})
                    m["scale"] = {"x": s.get("x", 0), "y": s.get("y", 0), "z": s.get("z", 0)}
                elif key == "arrows":
                    m["scale"] = {
                        "x": prim.get("shaft_length", 0) + prim.get("head_length", 0),
                        "y": prim.get("shaft_diameter", 0),
                        "z": prim.get("head_diameter", 0),
                    }
                elif key == "texts":
                    m["text"] = prim.get("text", "")
                    m["scale"] = {"z": prim.get("font_size", 0.1)}
                elif key == "models":
                    m["mesh_resource"] = prim.get("url", "")
                    m["scale"] = dict(prim.get("scale", {"x": 1, "y": 1, "z": 1}))
                elif key == "triangles":
                    pts = prim.get("points", []) or []
                    idx = prim.get("indices") or []
                    m["points"] = [pts[j] for j in idx] if idx else list(pts)
                    m["scale"] = {"x": 1, "y": 1, "z": 1}
                m["color"] = dict(prim.get("color", {}))
                markers.append(m)
        for prim in e.get("lines", []) or []:
            pts = prim.get("points", []) or []
            if int(prim.get("type", 0)) == 1 and pts:  # LINE_LOOP: close it
                pts = [*pts, pts[0]]
            m = dict(
                common,
                id=i,
                type=5 if int(prim.get("type", 0)) == 2 else 4,
                pose=_pose(prim.get("pose")),
                scale={"x": prim.get("thickness", 0.01)},
                color=dict(prim.get("color", {})),
                points=pts,
            )
            i += 1
            markers.append(m)
    return markers


def to_ros(schema: str, msg: dict) -> dict:
    """The fields of the ROS message that a run message of ``schema`` becomes."""
    if schema == "foxglove.FrameTransform":
        return {"transforms": [_transform(msg)]}
    if schema == "foxglove.FrameTransforms":
        return {"transforms": [_transform(t) for t in msg.get("transforms", [])]}
    if schema == "foxglove.PoseInFrame":
        return {"header": _header(msg), "pose": _pose(msg.get("pose"))}
    if schema == "foxglove.PosesInFrame":
        return {"header": _header(msg), "poses": [_pose(p) for p in msg.get("poses", [])]}
    if schema == "foxglove.JointStates":
        joints = msg.get("joints", [])
        return {
            "header": _header(msg),
            "name": [j.get("name", "") for j in joints],
            "position": [float(j.get("position", 0.0)) for j in joints],
            "velocity": [float(j.get("velocity", 0.0)) for j in joints],
            "effort": [float(j.get("effort", 0.0)) for j in joints],
        }
    if schema == "foxglove.PointCloud":
        return _point_cloud(msg)
    if schema == "foxglove.SceneUpdate":
        return {"markers": _markers(msg)}
    return {"data": json.dumps(msg, separators=(",", ":"))}


def run_metadata(run) -> dict:
    return {
        "command": run.command,
        "argv": run.argv,
        "config": run.config,
        "seed": run.seed,
        "versions": run.versions,
        "start_time": run.start_time,
        "end_time": run.end_time,
        "exit_status": run.exit_status,
        "truncated": run.truncated,
        "summary": run.summary,
        "inputs": run.inputs,
    }


def typestore(fmt: str):
    """The rosbags typestore of ``fmt``: ROS 2 Humble, or ROS 1 Noetic with tf2_msgs added."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    if fmt == "rosbag2":
        return get_typestore(Stores.ROS2_HUMBLE)
    store = get_typestore(Stores.ROS1_NOETIC)
    if "tf2_msgs/msg/TFMessage" not in store.types:
        # Noetic's store lacks tf2_msgs; its one message is a list of stamped transforms
        store.register(
            get_types_from_msg(
                "geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"
            )
        )
    return store


def export(run, fmt: str, out: Path | str) -> dict[str, int]:
    """Write ``run`` (a ``Run``) as a bag at ``out``; message count per topic written."""
    if fmt not in FORMATS:
        from manipcli.errors import unknown

        raise unknown("export format", fmt, FORMATS)
    out = Path(out)
    if out.exists():
        raise BadInput(f"{out} already exists", "remove it or give another --out")
    out.parent.mkdir(parents=True, exist_ok=True)
    ros2 = fmt == "rosbag2"
    store = typestore(fmt)
    serialize = store.serialize_cdr if ros2 else store.serialize_ros1
    from manipcli.atomic import temporary_dir

    tmp_dir = temporary_dir(out)
    tmp = tmp_dir / out.name
    counts: dict[str, int] = {}
    try:
        if ros2:
            from rosbags.rosbag2 import Writer

            writer = Writer(tmp, version=8)
        else:
            from rosbags.rosbag1 import Writer

            writer = Writer(tmp)
        with writer:
            connections: dict[str, Any] = {}

            def put(topic: str, msgtype: str, fields: dict, ns: int) -> None:
                conn = connections.get(topic)
                if conn is None:
                    conn = connections[topic] = writer.add_connection(
                        topic, msgtype, typestore=store
                    )
                writer.write(
                    conn, int(ns), bytes(serialize(build(store, msgtype, fields), msgtype))
                )
                counts[topic] = counts.get(topic, 0) + 1

            start = min((m.log_time_ns for m in run.messages), default=0)
            put(RUN_TOPIC, STRING, {"data": json.dumps(run_metadata(run))}, start)
            for m in sorted(run.messages, key=lambda m: m.log_time_ns):
                put(m.topic, ros_type(m.schema), to_ros(m.schema, m.data), m.log_time_ns)
        os.replace(tmp, out)
    finally:
        shutil.rmtree(tmp_dir, ignore_errors=True)
    return counts
