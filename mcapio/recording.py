"""A mission's MCAP recording, written (the recorder) and read (every offline tool).

One channel per key, `message_encoding = "json"`, and a `jsonschema` schema per
message type named after the type; the derived channels (`swarm.view.derived`: `/scene`,
`/log`, ..., read back as plain dicts) beside them. Message bytes are stored exactly
as they came off the bus. `log_time` is the receive wall time and `publish_time` the
sender's sim time, both in ns. I/O is a stream passed in, so tests use BytesIO.

This is a layer of its own, above the core (which imports no mcap) and below the
agents and the offline tools, which both import it.
"""

from __future__ import annotations

import json
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import IO, Any

import zstandard
from mcap.exceptions import McapError
from mcap.records import Channel, Footer, Metadata, Schema
from mcap.records import Message as McapMessage
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from schemas.foxglove import DERIVED_TYPES, SCENE_SCHEMA
from schemas.messages import Message
from schemas.scenario import Scenario
from swarm.mission.scenario import from_json, parse
from swarm.view.derived import schema_bytes
from swarm.wire import codec


class RecordingWriter:
    """Writes a mission recording to a binary stream; `flush()` makes everything so far durable."""

    def __init__(self, stream: IO[bytes], chunk_size: int = 256 * 1024) -> None:
        self._stream = stream
        self._writer = Writer(stream, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library="sar-swarm")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._seq: dict[int, int] = {}
        self.count = 0
        self.bytes = 0

    def _schema(self, name: str) -> int:
        sid = self._schemas.get(name)
        if sid is None:
            data = schema_bytes(name)
            sid = self._writer.register_schema(name=name, encoding="jsonschema", data=data)
            self._schemas[name] = sid
        return sid

    def write(self, topic: str, type_name: str, data: bytes, log_ns: int, publish_ns: int) -> None:
        """Store one message on `topic`'s channel (created on first use) exactly as given."""
        cid = self._channels.get(topic)
        if cid is None:
            cid = self._writer.register_channel(
                topic=topic, message_encoding="json", schema_id=self._schema(type_name)
            )
            self._channels[topic] = cid
        seq = self._seq.get(cid, 0)
        self._seq[cid] = seq + 1
        self._writer.add_message(
            channel_id=cid,
            log_time=log_ns,
            data=data,
            publish_time=max(publish_ns, 0),
            sequence=seq,
        )
        self.count += 1
        self.bytes += len(data)

    def metadata(self, name: str, data: dict[str, str]) -> None:
        """A named string map, e.g. the scenario the run was launched from."""
        self._writer.add_metadata(name, data)

    def flush(self) -> None:
        """Close the chunk in progress and flush the stream (at least once a second)."""
        self._writer.flush()

    def finish(self) -> None:
        """Write the summary and index; the file is then complete."""
        self._writer.finish()


@dataclass(frozen=True)
class Record:
    """One recorded message: its channel, times, exact bytes and the decoded value."""

    topic: str
    schema: str
    log_ns: int
    publish_ns: int
    data: bytes
    message: Message | dict[str, Any] | None

    @property
    def t(self) -> float:
        """The sender's sim time in seconds."""
        return self.publish_ns / 1e9


@dataclass
class Recording:
    """Everything read from one file, in file order."""

    records: list[Record] = field(default_factory=list)
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    complete: bool = False
    error: str | None = None

    def scenario(self) -> Scenario | None:
        """The scenario the run was launched from, if the recorder stored it."""
        meta = self.metadata.get("scenario")
        if meta is None:
            return None
        if "json" in meta:  # since geographic scenarios: the scenario as loaded
            return from_json(meta["json"])
        return parse(meta["toml"], meta.get("mission", "mission"))

    def messages(self, kind: type | None = None) -> Iterator[Record]:
        for r in self.records:
            if kind is None or isinstance(r.message, kind):
                yield r

    def bus(self) -> Iterator[tuple[str, Message]]:
        """(key, message) of every decoded bus message in file order (no derived channels, no
        junk)."""
        for r in self.records:
            if r.message is not None and not isinstance(r.message, dict):
                yield r.topic, r.message


def read(stream: IO[bytes]) -> Recording:
    """Read a recording sequentially. A file cut short (a killed recorder) yields what it holds,
    with `complete = False` and the reason in `error`."""
    rec = Recording()
    try:
        for r in StreamReader(stream).records:
            if isinstance(r, Schema):
                rec.schemas[r.id] = r
            elif isinstance(r, Channel):
                rec.channels[r.id] = r
            elif isinstance(r, McapMessage):
                ch = rec.channels[r.channel_id]
                sch = rec.schemas.get(ch.schema_id)
                name = sch.name if sch is not None else ""
                rec.records.append(
                    Record(
                        ch.topic, name, r.log_time, r.publish_time, r.data, _decode(name, r.data)
                    )
                )
            elif isinstance(r, Metadata):
                rec.metadata[r.name] = dict(r.metadata)
            elif isinstance(r, Footer):
                rec.complete = True
    except (
        McapError,
        EOFError,
        ValueError,
        KeyError,
        OSError,
        struct.error,
        zstandard.ZstdError,
    ) as exc:
        rec.error = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
    return rec


def _decode(schema: str, data: bytes) -> Message | dict[str, Any] | None:
    """A bus message; a derived channel's message (`/scene`, `/log`, ...) as a JSON dict."""
    try:
        if schema == SCENE_SCHEMA or schema in DERIVED_TYPES:
            doc = json.loads(data)
            return doc if isinstance(doc, dict) else None
        return codec.decode(data)
    except codec.DecodeError + (ValueError,):
        return None
