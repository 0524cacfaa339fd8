"""The one error of scenario loading."""

from __future__ import annotations

import contextlib
import re
from collections.abc import Iterator

import msgspec

_FIELD = re.compile(r"^Object (?:contains unknown|missing required) field `([^`]+)`")
_AT = re.compile(r"^(?P<msg>.*?)(?: - at `\$(?P<path>[^`]*)`)?$", re.S)


class ScenarioError(ValueError):
    """A scenario that cannot be used; `path` is the offending field, e.g. `uavs[2].home`,
    or the file a scenario names."""

    def __init__(self, path: str, message: str) -> None:
        super().__init__(f"{path}: {message}" if path else message)
        self.path = path
        self.message = message


@contextlib.contextmanager
def decoding(prefix: str = "", what: str = "TOML") -> Iterator[None]:
    """Turn msgspec's errors into ScenarioError naming the field (under `prefix`)."""
    try:
        yield
    except msgspec.ValidationError as exc:
        m = _AT.match(str(exc))
        assert m is not None
        path = (m.group("path") or "").lstrip(".")
        msg = m.group("msg")
        field = _FIELD.match(msg)
        if field:
            path = f"{path}.{field.group(1)}" if path else field.group(1)
        if prefix:
            path = f"{prefix}.{path}" if path and not path.startswith("[") else prefix + path
        raise ScenarioError(path or "<root>", msg) from None
    except msgspec.DecodeError as exc:
        raise ScenarioError("<file>", f"not a valid {what} document ({exc})") from None
    except UnicodeError as exc:  # a str holding lone surrogates
        raise ScenarioError("<file>", f"not a valid {what} document ({exc})") from None
    except RecursionError:  # the TOML parser recurses into nested arrays and tables
        raise ScenarioError(
            "<file>", "not a scenario: arrays or tables nested too deeply"
        ) from None
