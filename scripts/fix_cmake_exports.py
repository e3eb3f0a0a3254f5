"""Rewrite the build-machine include paths baked into the ROS message wheels' cmake exports.

The ``ros-jazzy-*`` message wheels ship ``share/*/cmake/*__rosidl_generator_pyExport.cmake`` files
whose ``INTERFACE_INCLUDE_DIRECTORIES`` name the wheel builder's interpreter
(``/opt/python/cp311-cp311/include/python3.11`` and its numpy include). CMake refuses include
paths that do not exist, so building an interface package against the venv fails. This script
replaces those paths with the running interpreter's include directory and numpy's, only inside
the given prefix (the project's venv). It is idempotent: files already fixed are left alone.

Usage: python fix_cmake_exports.py <venv prefix>
"""

from __future__ import annotations

import re
import sys
import sysconfig
from pathlib import Path

_BUILDER_PATH = re.compile(r'/opt/python/cp3\d+-cp3\d+/[^;"\s]*')


def _replacement(path: str, python_include: str, numpy_include: str) -> str:
    if '/numpy/' in path:
        return numpy_include
    return python_include


def fix(prefix: Path) -> int:
    """Rewrite every export file under ``prefix/share``; return how many files changed."""
    import numpy  # noqa: PLC0415  (only this script needs numpy, and only inside the venv)

    python_include = sysconfig.get_paths()['include']
    numpy_include = numpy.get_include()
    changed = 0
    for export in sorted(prefix.glob('share/*/cmake/*Export*.cmake')):
        text = export.read_text()
        new = _BUILDER_PATH.sub(
            lambda m: _replacement(m.group(0), python_include, numpy_include), text)
        if new != text:
            export.write_text(new)
            changed += 1
    return changed


def main() -> int:
    if len(sys.argv) != 2:
        print('usage: fix_cmake_exports.py <venv prefix>', file=sys.stderr)
        return 2
    prefix = Path(sys.argv[1]).resolve()
    if not (prefix / 'pyvenv.cfg').is_file():
        print(f'fix_cmake_exports: {prefix} is not a virtual environment; refusing to edit it.',
              file=sys.stderr)
        return 2
    print(f'fix_cmake_exports: rewrote {fix(prefix)} cmake export file(s) in {prefix}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
