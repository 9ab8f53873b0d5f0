"""Where the package's shipped data (config/, bags/, msg_defs/, launch/) are, and file references.

Two layouts, decided by where this module was imported from, never by the
current directory:

- the source tree (a checkout, the editable venv install, a colcon
  ``--symlink-install``): the data sit next to the package, ``<repo>/config``;
- an installed package (colcon, ``pip install``): the data are in the package's
  share directory, found the ROS way through the ament index
  (``ament_index_python.get_package_share_directory``, i.e. ``AMENT_PREFIX_PATH``,
  which ``source install/setup.bash`` sets), or in ``<sys.prefix>/share`` when
  that prefix carries the package's ament index marker (a pip install into the
  interpreter's prefix, where no setup script extends ``AMENT_PREFIX_PATH``).

A path written inside a params file or a study file is resolved by
:func:`resolve_reference`: relative to that file's folder, or
``package://<package>/<path>`` inside a package's share directory.
"""

from __future__ import annotations

import functools
import os
import sys
from pathlib import Path

from hems_vibration.errors import InputError

PACKAGE = "hems_vibration"
#: prefix of a package-relative reference, as in ROS URDF/launch files: ``package://hems_vibration/bags/x.mcap``
PACKAGE_SCHEME = "package://"


@functools.lru_cache(maxsize=1)  # where this module lives does not change while it runs
def source_root() -> Path | None:
    """The source tree this module was imported from, or None for an installed copy.

    A source tree has this package's package.xml and setup.py next to the module's folder;
    an install (``.../site-packages/hems_vibration``) has neither.
    """
    root = Path(__file__).resolve().parents[1]
    xml = root / "package.xml"
    if (root / "setup.py").is_file() and xml.is_file() and f"<name>{PACKAGE}</name>" in xml.read_text("utf-8"):
        return root
    return None


def _marker(prefix: Path, package: str) -> Path:
    return prefix / "share" / "ament_index" / "resource_index" / "packages" / package


def package_share(package: str = PACKAGE) -> Path:
    """Share directory of ``package``: the source tree for this package when imported from it, else the
    ament index, else ``sys.prefix`` if it holds the package's ament index marker.

    Raises :class:`InputError` naming every place looked in.
    """
    if package == PACKAGE:
        root = source_root()
        if root is not None:
            return root
    tried = []
    if os.environ.get("AMENT_PREFIX_PATH"):
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

        try:
            return Path(get_package_share_directory(package))
        except PackageNotFoundError:
            tried.append(f"the ament index (AMENT_PREFIX_PATH={os.environ['AMENT_PREFIX_PATH']})")
    else:
        tried.append("the ament index (AMENT_PREFIX_PATH is not set: source install/setup.bash)")
    if _marker(Path(sys.prefix), package).is_file():
        return Path(sys.prefix) / "share" / package
    tried.append(f"{sys.prefix} (no ament index marker for {package})")
    raise InputError(f"package {package!r} not found: looked in " + "; ".join(tried))


def data_path(relative: str | Path) -> Path:
    """Absolute path of a shipped data file, e.g. ``data_path("config/cabin/demo_cabin.yaml")``.

    Raises FileNotFoundError naming the share directory looked in (an InputError when
    the package's share directory itself cannot be found).
    """
    p = package_share() / relative
    if not p.exists():
        raise FileNotFoundError(f"{relative}: not found in {p.parent}")
    return p


def resolve_reference(value: str, base_dir: str | Path | None, where: str = "") -> str:
    """A file reference as an absolute path (a string; ``""`` stays ``""``).

    ``package://<package>/<path>``: inside that package's share directory (this
    package: the source tree or the install, see :func:`package_share`); an absolute
    path: as is; a relative path: relative to ``base_dir``, the folder of the params
    or study file it was written in (``None``: given on the command line, so relative
    to the current directory, as any command-line path). Existence is checked by the
    reader, which names the reference as written. ``where`` (file and field) prefixes errors.
    """
    if not value:
        return value
    if value.startswith(PACKAGE_SCHEME):
        package, _, rel = value[len(PACKAGE_SCHEME):].partition("/")
        pre = f"{where}: " if where else ""
        if not package or not rel:
            raise InputError(f"{pre}{value!r}: expected {PACKAGE_SCHEME}<package>/<path>")
        try:
            return str(package_share(package) / rel)
        except InputError as exc:
            raise InputError(f"{pre}{value!r}: {exc}") from None
    p = Path(value).expanduser()
    if p.is_absolute():
        return str(p)
    return str((Path(base_dir) / p if base_dir is not None else p).resolve())
