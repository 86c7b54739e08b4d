"""Writing run files: one MCAP file per invocation of a manip command.

A run file holds

- metadata ``manip.run`` (written first): command, command line, resolved config,
  manip and plugin versions, seed, start time;
- attachments of the input artifacts it read (or only their hashes, for big ones),
  listed with their hashes in metadata ``manip.inputs``;
- typed channels with JSON schemas: Foxglove's published schemas for spatial data
  (``foxglove.FrameTransform``, ``foxglove.SceneUpdate``, ``foxglove.PointCloud``,
  ``foxglove.PoseInFrame``, ``foxglove.Log``) so a run opens in Foxglove's 3D panel,
  and manip's own schemas (``manip.Trial``…) for trial records;
- metadata ``manip.run.end`` (written last): end time, exit status, summary and the
  artifacts written.

Trial records are flushed as complete chunks as soon as they are written, so a process
killed mid-run leaves a file whose complete chunks ``manipcli.runs.reader`` recovers.
"""

from __future__ import annotations

import hashlib
import json
import secrets
import sys
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from manipcli.runs import schemas

ATTACH_LIMIT = 8 * 1024 * 1024  # inputs larger than this are recorded by hash only
PROFILE = "manip"


def run_file_name(command: str, now: datetime | None = None, short_id: str | None = None) -> str:
    """``<UTC timestamp>-<command>-<short id>.mcap``."""
    now = now or datetime.now(UTC)
    stamp = now.strftime("%Y%m%dT%H%M%S") + f"{now.microsecond // 1000:03d}Z"
    return f"{stamp}-{command.replace(' ', '-')}-{short_id or secrets.token_hex(3)}.mcap"


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _default(obj: Any) -> Any:
    """JSON encoding of the numpy values and paths that trial records carry."""
    if isinstance(obj, Path):
        return str(obj)
    tolist = getattr(obj, "tolist", None)
    if tolist is not None:
        return tolist()
    raise TypeError(f"{type(obj).__name__} is not JSON serialisable")


def dumps(obj: Any) -> str:
    return json.dumps(obj, default=_default, allow_nan=False, separators=(",", ":"))


class RunWriter:
    """An open run file. Use as a context manager or call ``finish``."""

    def __init__(
        self,
        path: Path,
        *,
        command: str,
        argv: list[str],
        config: dict,
        seed: int,
        versions: dict[str, str],
        chunk_size: int = 256 * 1024,
        compression: str = "zstd",
    ) -> None:
        from mcap.writer import CompressionType, Writer

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "wb")  # noqa: SIM115 - closed by finish()
        kind = {
            "zstd": CompressionType.ZSTD,
            "lz4": CompressionType.LZ4,
            "none": CompressionType.NONE,
        }
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=kind[compression])
        self._writer.start(profile=PROFILE, library=f"manip {versions.get('manip', '?')}")
        self._channels: dict[str, int] = {}
        self._schemas: dict[str, int] = {}
        self.inputs: list[dict[str, Any]] = []
        self.artifacts: list[str] = []
        self.trials_written = 0
        self.start_ns = time.time_ns()
        self._finished = False
        self._writer.add_metadata(
            "manip.run",
            {
                "command": command,
                "argv": json.dumps(argv),
                "config": json.dumps(config, sort_keys=True),
                "seed": str(seed),
                "versions": json.dumps(versions, sort_keys=True),
                "start_time": datetime.now(UTC).isoformat(),
                "python": sys.version.split()[0],
            },
        )
        self._writer.flush()

    # -- channels -------------------------------------------------------------------
    def _channel(self, topic: str, schema_name: str) -> int:
        channel = self._channels.get(topic)
        if channel is not None:
            return channel
        schema_id = self._schemas.get(schema_name)
        if schema_id is None:
            schema_id = self._writer.register_schema(
                name=schema_name, encoding="jsonschema", data=schemas.schema_bytes(schema_name)
            )
            self._schemas[schema_name] = schema_id
        channel = self._writer.register_channel(
            topic=topic, message_encoding="json", schema_id=schema_id
        )
        self._channels[topic] = channel
        return channel

    def write(
        self, topic: str, schema_name: str, message: dict, log_time_ns: int | None = None
    ) -> None:
        """Write one JSON message on ``topic`` (registered with ``schema_name`` on first use)."""
        channel = self._channel(topic, schema_name)
        now = time.time_ns() if log_time_ns is None else int(log_time_ns)
        self._writer.add_message(
            channel_id=channel, log_time=now, publish_time=now, data=dumps(message).encode()
        )

    def trial(self, index: int, record: dict, schema_name: str = "manip.Trial") -> None:
        """Write trial ``index``'s record and flush it as a complete chunk."""
        self.write("/manip/trials", schema_name, {"index": int(index), "record": record})
        self.trials_written += 1
        self._writer.flush()

    def log(self, level: str, message: str, name: str = "manip") -> None:
        from manipcli.runs import foxglove

        self.write("/manip/log", "foxglove.Log", foxglove.log(level, message, name))

    def flush(self) -> None:
        self._writer.flush()

    # -- inputs and outputs -----------------------------------------------------------
    def add_input(self, path: Path, role: str) -> str:
        """Record an input artifact: attach it (if small) and record its hash."""
        path = Path(path)
        digest = sha256_file(path)
        size = path.stat().st_size
        attached = size <= ATTACH_LIMIT
        if attached:
            now = time.time_ns()
            self._writer.add_attachment(
                create_time=int(path.stat().st_mtime_ns),
                log_time=now,
                name=str(path),
                media_type="application/octet-stream",
                data=path.read_bytes(),
            )
        self.inputs.append(
            {"path": str(path), "role": role, "sha256": digest, "bytes": size, "attached": attached}
        )
        return digest

    def add_artifact(self, path: Path | str) -> None:
        self.artifacts.append(str(path))

    # -- end --------------------------------------------------------------------------
    def finish(
        self, exit_status: int, summary: dict | None = None, error: str | None = None
    ) -> None:
        if self._finished:
            return
        self._finished = True
        self._writer.add_metadata("manip.inputs", {"inputs": json.dumps(self.inputs)})
        self._writer.add_metadata(
            "manip.run.end",
            {
                "end_time": datetime.now(UTC).isoformat(),
                "exit_status": str(exit_status),
                "summary": dumps(summary or {}),
                "artifacts": json.dumps(self.artifacts),
                "error": error or "",
                "trials": str(self.trials_written),
            },
        )
        self._writer.finish()
        self._file.close()

    def __enter__(self) -> RunWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.finish(0 if exc_type is None else 1, error=None if exc is None else str(exc))
