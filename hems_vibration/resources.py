"""Where the package's data files (config/, bags/, msg_defs/) are.

In a source checkout or an editable install they sit next to the package
(``<repo>/config``); in an installed package (pip, colcon, ``ros2 run``) they are
in ``<prefix>/share/hems_vibration``. One function resolves both, so no module
hard-codes either layout.
"""

from __future__ import annotations

import sys
from pathlib import Path

PACKAGE = "hems_vibration"


def data_roots() -> tuple[Path, ...]:
    """Candidate roots, most specific first: the source tree, then the install share dir."""
    return (Path(__file__).resolve().parents[1], Path(sys.prefix) / "share" / PACKAGE)


def data_path(relative: str | Path) -> Path:
    """Absolute path of a shipped data file, e.g. ``data_path("config/cabin/demo_cabin.yaml")``.

    Raises FileNotFoundError naming every place looked in.
    """
    tried = [root / relative for root in data_roots()]
    for p in tried:
        if p.exists():
            return p
    raise FileNotFoundError(f"{relative}: not found in " + ", ".join(str(p.parent) for p in tried))
