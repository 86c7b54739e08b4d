"""Reading run files, including files cut short by a crash.

The stock ``mcap`` reader seeks to the summary at the end of the file and fails
outright when the process that wrote it was killed. ``read_run`` reads the file as a
stream instead and keeps every record up to the last complete chunk, flagging the run
as ``truncated``. A file that is not MCAP, or an MCAP file that manip did not write, is
refused with ``BadInput``.
"""

from __future__ import annotations

import json
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from manipcli.errors import BadInput

MAGIC = b"\x89MCAP0\r\n"


@dataclass
class Message:
    topic: str
    schema: str
    log_time_ns: int
    data: dict


@dataclass
class Run:
    """A run file's metadata, messages and trials as Python objects."""

    path: Path
    command: str
    argv: list[str]
    config: dict | None
    seed: int
    versions: dict[str, str]
    start_time: str
    end_time: str | None = None
    exit_status: int | None = None
    summary: dict = field(default_factory=dict)
    artifacts: list[str] = field(default_factory=list)
    inputs: list[dict] = field(default_factory=list)
    attachments: dict[str, bytes] = field(default_factory=dict)
    messages: list[Message] = field(default_factory=list)
    truncated: bool = False
    truncation_error: str | None = None

    @property
    def complete(self) -> bool:
        """True when the run ended and its file was closed properly."""
        return not self.truncated and self.exit_status is not None

    @property
    def trials(self) -> list[dict]:
        """Trial records ordered by trial index (the order of finishing is irrelevant)."""
        found = {
            m.data["index"]: m.data["record"] for m in self.messages if m.topic == "/manip/trials"
        }
        return [found[i] for i in sorted(found)]

    def topics(self) -> dict[str, int]:
        counts: dict[str, int] = {}
        for m in self.messages:
            counts[m.topic] = counts.get(m.topic, 0) + 1
        return counts

    def iter_topic(self, topic: str) -> Iterator[Message]:
        return (m for m in self.messages if m.topic == topic)

    def trial_array(self, key: str, dtype: Any = float) -> np.ndarray:
        """The field ``key`` of every trial record as an array (dotted keys descend)."""
        out = []
        for record in self.trials:
            value: Any = record
            for part in key.split("."):
                value = value[part]
            out.append(value)
        return np.asarray(out, dtype=dtype)


def _is_mcap(path: Path) -> bool:
    with open(path, "rb") as f:
        return f.read(len(MAGIC)) == MAGIC


def iter_records(path: Path) -> tuple[list, str | None]:
    """Every record up to the last complete chunk, and the error that stopped reading early."""
    from mcap.exceptions import McapError
    from mcap.stream_reader import StreamReader

    records: list = []
    error: str | None = None
    with open(path, "rb") as f:
        reader = StreamReader(f, validate_crcs=True, record_size_limit=1 << 31)
        try:
            for record in reader.records:
                records.append(record)
        except (McapError, struct.error, EOFError, ValueError, OSError) as exc:
            error = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
        except Exception as exc:  # noqa: BLE001 - decompressors raise their own error types
            error = f"{type(exc).__name__}: {exc}"
    return records, error


def read_run(path: Path | str, *, attachments: bool = False) -> Run:
    """Read a manip run file; raise ``BadInput`` if it is not one."""
    from mcap.records import Attachment, Channel, Footer, Metadata, Schema
    from mcap.records import Message as McapMessage

    path = Path(path)
    if not path.exists():
        raise BadInput(f"{path} does not exist", "give the path of a run file (runs/*.mcap)")
    if path.is_dir():
        raise BadInput(
            f"{path} is a folder", "give a run file, or use `manip analyse` on the folder"
        )
    if not _is_mcap(path):
        raise BadInput(
            f"{path} is not an MCAP file", "give a run file written by manip (runs/*.mcap)"
        )

    records, error = iter_records(path)
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, str]] = {}
    meta: dict[str, dict[str, str]] = {}
    messages: list[Message] = []
    files: dict[str, bytes] = {}
    footer = False
    for record in records:
        if isinstance(record, Schema):
            schemas[record.id] = record.name
        elif isinstance(record, Channel):
            channels[record.id] = (record.topic, schemas.get(record.schema_id, ""))
        elif isinstance(record, McapMessage):
            topic, schema = channels.get(record.channel_id, ("?", ""))
            try:
                data = json.loads(record.data)
            except ValueError:
                continue
            messages.append(Message(topic, schema, record.log_time, data))
        elif isinstance(record, Metadata):
            meta.setdefault(record.name, dict(record.metadata))
        elif isinstance(record, Attachment) and attachments:
            files[record.name] = bytes(record.data)
        elif isinstance(record, Footer):
            footer = True

    head = meta.get("manip.run")
    if head is None:
        raise BadInput(
            f"{path} is an MCAP file but not a manip run", "give a run file written by manip"
        )
    end = meta.get("manip.run.end")
    run = Run(
        path=path,
        command=head.get("command", "?"),
        argv=json.loads(head.get("argv", "[]")),
        config=json.loads(head["config"]) if head.get("config") else None,
        seed=int(head.get("seed", "0")),
        versions=json.loads(head.get("versions", "{}")),
        start_time=head.get("start_time", ""),
        messages=messages,
        attachments=files,
        truncated=error is not None or not footer,
        truncation_error=error if error is not None else (None if footer else "no footer"),
    )
    if end is not None:
        run.end_time = end.get("end_time")
        run.exit_status = int(end.get("exit_status", "1"))
        run.summary = json.loads(end.get("summary") or "{}")
        run.artifacts = json.loads(end.get("artifacts") or "[]")
    if "manip.inputs" in meta:
        run.inputs = json.loads(meta["manip.inputs"].get("inputs", "[]"))
    return run
