"""Writing a mission's MCAP recording, for the recorder (the reader is `swarm.tools.recording`).

One channel per key, `message_encoding = "json"`, and a `jsonschema` schema per
message type named after the type; the derived channels (`swarm.derived`) beside
them. Message bytes are stored exactly as they came off the bus. `log_time` is the
receive wall time and `publish_time` the sender's sim time, both in ns. I/O is a
stream passed in, so tests use BytesIO.
"""

from __future__ import annotations

from typing import IO

from mcap.writer import CompressionType, Writer

from swarm.derived import schema_bytes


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
