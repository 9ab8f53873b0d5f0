"""YAML parsing for every configuration file of the project.

One place chooses the loader: libyaml's C ``CSafeLoader`` when PyYAML was built
with it (about 10x faster than the pure-Python loader, which matters when a
ranking run reads a subject file per candidate element), else ``SafeLoader``.
Both are safe loaders: no arbitrary Python objects.

Floats follow YAML 1.2 as well as 1.1: PyYAML implements YAML 1.1, whose float
pattern needs a dot, so ``1e30`` or ``5e-3`` would load as the *string* "1e30" and a
numeric field would refuse it as "not a number"; :class:`Loader` also resolves a
plain scalar with an exponent and no dot or no exponent sign as a float (``1e30``,
``1.5e3``, ``-2E+5``). Quoted scalars stay strings.
"""

from __future__ import annotations

import difflib
import re
from collections.abc import Iterable
from pathlib import Path
from typing import IO, Any

import yaml

from hems_vibration.errors import InputError


class Loader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):  # type: ignore[misc]
    """The project's safe loader (libyaml when available) with YAML 1.2 exponent floats."""


# exponent floats YAML 1.1 misses (no dot, or no sign after the e: 1e30, 1.5e3); ints
# and the other floats are matched by PyYAML's own resolvers, tried first
Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."))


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


def did_you_mean(key: str, known: Iterable[str]) -> str:
    """`` (did you mean 'x'?)`` for the closest of ``known`` to a misspelt ``key``, else ``""``."""
    close = difflib.get_close_matches(str(key), [str(k) for k in known], n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""
