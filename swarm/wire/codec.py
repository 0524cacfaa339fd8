"""One encoder and one decoder per message type, built once; JSON on the wire."""

from __future__ import annotations

import json
from typing import Any

import msgspec

from schemas.messages import MESSAGE_TYPES, Message

_encoder = msgspec.json.Encoder()
_decoder: msgspec.json.Decoder[Message] = msgspec.json.Decoder(Message)
_typed: dict[type, msgspec.json.Decoder[Any]] = {t: msgspec.json.Decoder(t) for t in MESSAGE_TYPES}

DecodeError = (msgspec.DecodeError, msgspec.ValidationError)


def encode(msg: Message) -> bytes:
    """The exact bytes sent on the bus (and stored in recordings)."""
    return _encoder.encode(msg)


def decode(data: bytes) -> Message:
    """Any message, by its `type` tag. Raises msgspec.DecodeError / ValidationError."""
    return _decoder.decode(data)


def decode_as(kind: type[Any], data: bytes) -> Any:
    """A message that must be of one type (the type a key carries)."""
    return _typed[kind].decode(data)


def schema(kind: type) -> dict[str, Any]:
    """A self-contained JSON Schema of one message type (no `$ref` at the top)."""
    (one,), defs = msgspec.json.schema_components([kind], ref_template="#/$defs/{name}")
    name = kind.__name__
    body = dict(defs.pop(name)) if "$ref" in one else dict(one)
    body["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    if defs:
        body["$defs"] = defs
    return body


def schema_json(kind: type) -> str:
    """The schema as stable, pretty JSON text (what `swarm schemas` writes)."""
    return json.dumps(schema(kind), indent=2, sort_keys=True) + "\n"
