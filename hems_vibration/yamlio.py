"""YAML parsing for every configuration file of the project.

One place chooses the loader: libyaml's C ``CSafeLoader`` when PyYAML was built
with it (about 10x faster than the pure-Python loader, which matters when a
ranking run reads a subject file per candidate element), else ``SafeLoader``.
Both are safe loaders: no arbitrary Python objects.
"""

from __future__ import annotations

from typing import IO, Any

import yaml

Loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def safe_load(text: str | IO[str]) -> Any:
    """Parse one YAML document (same semantics as ``yaml.safe_load``)."""
    return yaml.load(text, Loader=Loader)  # noqa: S506 - a safe loader
