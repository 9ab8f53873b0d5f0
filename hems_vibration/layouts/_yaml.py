"""Small helpers for reading layout YAML with errors that name file, field and value."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml

from hems_vibration import yamlio
from hems_vibration.errors import InputError

__all__ = ["load_yaml", "Where"]


def load_yaml(path: str | Path, what: str) -> Any:
    """Parse a YAML file; a missing file or a syntax error raises :class:`InputError`."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{what} file {str(p)!r} does not exist")
    try:
        with p.open("r", encoding="utf-8") as fh:
            return yamlio.safe_load(fh)
    except yaml.YAMLError as exc:
        raise InputError(f"{p}: not valid YAML: {exc}") from None


class Where:
    """A position in a YAML document (``file: field.sub[2]``) for error messages."""

    def __init__(self, source: str, path: str = "") -> None:
        self.source = source
        self.path = path

    def __str__(self) -> str:
        return f"{self.source}: {self.path}" if self.path else self.source

    def __truediv__(self, key: str | int) -> Where:
        if isinstance(key, int):
            return Where(self.source, f"{self.path}[{key}]")
        return Where(self.source, f"{self.path}.{key}" if self.path else str(key))

    def error(self, message: str) -> InputError:
        return InputError(f"{self}: {message}")

    # ---- typed readers -------------------------------------------------------
    def mapping(self, value: Any, allowed: Sequence[str] | None = None) -> Mapping[str, Any]:
        if not isinstance(value, Mapping):
            raise self.error(f"must be a mapping, got {value!r}")
        if allowed is not None:
            for k in value:
                if k not in allowed:
                    raise (self / str(k)).error(
                        f"unknown field {k!r}{yamlio.did_you_mean(k, allowed)} (allowed: {', '.join(allowed)})"
                    )
        return value

    def sequence(self, value: Any) -> list[Any]:
        if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
            raise self.error(f"must be a list, got {value!r}")
        return list(value)

    def required(self, m: Mapping[str, Any], key: str) -> Any:
        if key not in m:
            raise self.error(f"missing required field {key!r}")
        return m[key]

    def string(self, value: Any) -> str:
        if isinstance(value, bool) or not isinstance(value, (str, int)):
            raise self.error(f"must be a string, got {value!r}")
        s = str(value)
        if not s:
            raise self.error("must not be empty")
        return s

    def name(self, value: Any) -> str:
        """A point or subject name: no dots, colons, slashes or blanks."""
        s = self.string(value)
        if any(c in s for c in ".:/ \t"):
            raise self.error(f"name {s!r} must not contain '.', ':', '/' or blanks")
        return s

    def number(self, value: Any, *, minimum: float | None = None, positive: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(f"must be a number, got {value!r}")
        x = float(value)
        if not math.isfinite(x):
            raise self.error(f"must be finite, got {value!r}")
        if positive and x <= 0:
            raise self.error(f"must be > 0, got {value!r}")
        if minimum is not None and x < minimum:
            raise self.error(f"must be >= {minimum}, got {value!r}")
        return x

    def integer(self, value: Any, *, minimum: int | None = None) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(f"must be an integer, got {value!r}")
        if minimum is not None and value < minimum:
            raise self.error(f"must be >= {minimum}, got {value!r}")
        return int(value)

    def boolean(self, value: Any) -> bool:
        if not isinstance(value, bool):
            raise self.error(f"must be true or false, got {value!r}")
        return value

    def names(self, value: Any) -> tuple[str, ...]:
        """A name or a list of names."""
        if isinstance(value, (str, int)) and not isinstance(value, bool):
            return (self.string(value),)
        return tuple((self / i).string(v) for i, v in enumerate(self.sequence(value)))
