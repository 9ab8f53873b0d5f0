"""Rewrite the build container's include paths in the ROS 2 msg wheels' CMake exports.

The PyPI ROS 2 message wheels ship ``*__rosidl_generator_pyExport.cmake`` files
whose INTERFACE_INCLUDE_DIRECTORIES name ``/opt/python/cpXY-cpXY/include/pythonX.Y``
and that container's numpy include. CMake rejects non-existent include
directories, so building our own interface package against them fails. This
rewrites those two paths to this interpreter's include dir and numpy's.
Idempotent: run it after every install of the wheels.
"""

from __future__ import annotations

import re
import sys
import sysconfig
from pathlib import Path

import numpy


def main(prefix: str) -> int:
    py_inc = sysconfig.get_paths()["include"]
    np_inc = numpy.get_include()
    pattern = re.compile(r'INTERFACE_INCLUDE_DIRECTORIES "([^"]*)"')
    fixed = 0
    for path in Path(prefix, "share").glob("*/cmake/*__rosidl_generator_pyExport.cmake"):
        text = path.read_text()

        def repl(m: re.Match[str]) -> str:
            dirs = []
            for d in m.group(1).split(";"):
                if d.startswith("/opt/python/"):
                    d = np_inc if "numpy" in d else py_inc
                dirs.append(d)
            return 'INTERFACE_INCLUDE_DIRECTORIES "%s"' % ";".join(dirs)

        new = pattern.sub(repl, text)
        if new != text:
            path.write_text(new)
            fixed += 1
    print(f"fix_ros_wheels: rewrote include paths in {fixed} CMake export file(s)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else sys.prefix))
