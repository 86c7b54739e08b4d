"""Fitted post-grasp models on disk: a folder with ``model.json`` and ``arrays.npz``.

- ``arrays.npz``: every learned array (``numpy.load(..., allow_pickle=False)``);
- ``model.json``: ``schema_version``, ``kind`` ("sensing" | "task"), the estimator's
  hyperparameters, ``input_hash`` (sha256 over the run files it was fitted on, so a
  model fitted on other data is told apart), the inputs, a manifest of the arrays (name,
  shape, dtype), the sha256 of ``arrays.npz`` (a folder whose two files do not belong
  together is refused) and fit-time figures.

Nothing is pickled: loading rebuilds the estimator from the arrays (GP predictions are
recomputed from training points, weights and kernel hyperparameters). A folder appears
whole or not at all (built beside its final place, then renamed).
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from manipcli.errors import BadInput

SCHEMA_VERSION = 1
KINDS = ("sensing", "task")
JSON_NAME = "model.json"
ARRAYS_NAME = "arrays.npz"


def runs_hash(digests: list[str]) -> str:
    """sha256 over the sorted sha256 digests of the input run files."""
    h = hashlib.sha256()
    for d in sorted(digests):
        h.update(d.encode())
    return h.hexdigest()


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _jsonable(v: Any) -> Any:
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, Path):
        return str(v)
    return v


def save_model(
    path: Path | str,
    *,
    kind: str,
    hyperparameters: dict,
    arrays: dict[str, np.ndarray],
    input_hash: str,
    inputs: list[dict] | None = None,
    info: dict | None = None,
) -> Path:
    """Write the model folder ``path`` atomically; returns it."""
    from manipcli import atomic

    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = atomic.temporary_dir(path)
    try:
        arrays = {k: np.ascontiguousarray(v) for k, v in arrays.items()}
        np.savez_compressed(tmp / ARRAYS_NAME, **arrays)
        meta = {
            "schema_version": SCHEMA_VERSION,
            "kind": kind,
            "hyperparameters": _jsonable(hyperparameters),
            "input_hash": input_hash,
            "inputs": _jsonable(inputs or []),
            "arrays": {
                k: {"shape": list(v.shape), "dtype": str(v.dtype)} for k, v in arrays.items()
            },
            "arrays_sha256": _sha256(tmp / ARRAYS_NAME),
            "created": datetime.now(UTC).isoformat(),
            "info": _jsonable(info or {}),
        }
        (tmp / JSON_NAME).write_text(json.dumps(meta, indent=1, allow_nan=False) + "\n")
        if path.exists():
            old = atomic.temporary_dir(path)
            os.replace(path, old / path.name)
            os.replace(tmp, path)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return path


def load_model(path: Path | str, kind: str) -> tuple[dict, dict[str, np.ndarray]]:
    """The metadata and arrays of the model folder ``path``; ``BadInput`` if it is not one."""
    path = Path(path)
    what = f"{kind} model"
    fix = f"give a folder written by `manip fit-{'sensing' if kind == 'sensing' else 'task'}`"
    if not (path / JSON_NAME).is_file() or not (path / ARRAYS_NAME).is_file():
        raise BadInput(f"{path} is not a {what} (no {JSON_NAME} and {ARRAYS_NAME})", fix)
    try:
        meta = json.loads((path / JSON_NAME).read_text())
    except (ValueError, UnicodeDecodeError) as exc:
        raise BadInput(f"{path / JSON_NAME} is not valid JSON ({exc})", fix) from None
    if not isinstance(meta, dict) or meta.get("kind") != kind:
        got = meta.get("kind") if isinstance(meta, dict) else None
        raise BadInput(f"{path} holds a model of kind {got!r}, not a {what}", fix)
    if meta.get("schema_version") != SCHEMA_VERSION:
        raise BadInput(
            f"{path} has schema_version {meta.get('schema_version')!r}; this manip reads "
            f"{SCHEMA_VERSION}",
            "re-fit the model with this version of manip",
        )
    if _sha256(path / ARRAYS_NAME) != meta.get("arrays_sha256"):
        raise BadInput(f"{path / ARRAYS_NAME} does not match {JSON_NAME} (changed or swapped)", fix)
    try:
        with np.load(path / ARRAYS_NAME, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except (ValueError, OSError) as exc:
        raise BadInput(f"cannot read {path / ARRAYS_NAME} ({exc})", fix) from None
    manifest = meta.get("arrays", {})
    if set(manifest) != set(arrays):
        raise BadInput(f"{path}: arrays {sorted(arrays)} differ from the manifest", fix)
    for name, spec in manifest.items():
        if list(arrays[name].shape) != spec.get("shape"):
            raise BadInput(f"{path}: array {name} has shape {arrays[name].shape}", fix)
    return meta, arrays


def arrays_sha256(path: Path | str) -> str:
    """The sha256 of a model folder's arrays as its ``model.json`` records it: the model's
    identity (two fits with the same arrays are the same model). Read from a folder that
    ``load_model`` accepted."""
    return str(json.loads((Path(path) / JSON_NAME).read_text()).get("arrays_sha256", ""))


def save_sensing(model, path: Path | str, *, input_hash: str, inputs=None, info=None) -> Path:
    """Save a fitted ``SensingModel``."""
    return save_model(
        path,
        kind="sensing",
        hyperparameters=model.get_params(),
        arrays=model.to_arrays(),
        input_hash=input_hash,
        inputs=inputs,
        info=info,
    )


def load_sensing(path: Path | str):
    """(SensingModel, metadata) of a sensing model folder."""
    from manipcli.postgrasp.sensing import SensingModel

    meta, arrays = load_model(path, "sensing")
    params = dict(meta["hyperparameters"])
    params["grid"] = tuple(params.get("grid", (81, 90)))
    try:
        return SensingModel.from_arrays(params, arrays), meta
    except (KeyError, ValueError, TypeError) as exc:
        raise BadInput(f"{path} is not a valid sensing model ({exc})", "re-fit it") from None


def save_task(model, path: Path | str, *, input_hash: str, inputs=None, info=None) -> Path:
    """Save a fitted ``TaskModel``."""
    return save_model(
        path,
        kind="task",
        hyperparameters=model.get_params(),
        arrays=model.to_arrays(),
        input_hash=input_hash,
        inputs=inputs,
        info=info,
    )


def load_task(path: Path | str):
    """(TaskModel, metadata) of a task model folder."""
    from manipcli.postgrasp.task_model import TaskModel

    meta, arrays = load_model(path, "task")
    try:
        return TaskModel.from_arrays(dict(meta["hyperparameters"]), arrays, meta), meta
    except (KeyError, ValueError, TypeError) as exc:
        raise BadInput(f"{path} is not a valid task model ({exc})", "re-fit it") from None
