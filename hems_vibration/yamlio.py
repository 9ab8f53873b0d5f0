"""YAML parsing for every configuration file of the project.

One place chooses the loader: libyaml's C ``CSafeLoader`` when PyYAML was built
with it (about 10x faster than the pure-Python loader, which matters when a
ranking run reads a subject file per candidate element), else ``SafeLoader``.
Both are safe loaders: no arbitrary Python objects.
"""

from __future__ import annotations

from pathlib import Path
from typing import IO, Any

import yaml

from hems_vibration.errors import InputError

Loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def safe_load(text: str | IO[str]) -> Any:
    """Parse one YAML document (same semantics as ``yaml.safe_load``)."""
    return yaml.load(text, Loader=Loader)  # noqa: S506 - a safe loader


def load_mapping(path: str | Path, what: str, error: type[Exception] = InputError) -> dict[str, Any]:
    """Parse a YAML file whose top level must be a mapping.

    ``what`` names the file's role in messages ("vehicle configuration file").
    A missing file, a syntax error and a non-mapping top level each raise
    ``error`` (an :class:`InputError` by default) naming the file.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise error(f"{p}: no such {what}") from None
    except (IsADirectoryError, PermissionError, UnicodeDecodeError) as exc:
        raise error(f"{p}: cannot read {what}: {exc}") from None
    try:
        data = safe_load(text)
    except yaml.YAMLError as exc:
        raise error(f"{p}: invalid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise error(f"{p}: expected a mapping at the top level of the {what}")
    return data
