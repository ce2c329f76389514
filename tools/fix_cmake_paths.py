"""Rewrite the wheel builder's absolute paths in the ROS 2 wheels' exported CMake files.

The ros-jazzy-* wheels are built under /opt/python/cpXY-cpXY; their exported CMake targets
name that interpreter's include dir and site-packages (for numpy's headers). CMake refuses to
generate when those paths do not exist, so we point them at this environment instead.
Idempotent: files already rewritten contain no builder path and are left alone.
"""

from __future__ import annotations

import re
import sys
import sysconfig
from pathlib import Path

BUILDER_INCLUDE = re.compile(r'/opt/python/cp\d+-cp\d+/include/python\d+\.\d+')
BUILDER_SITE = re.compile(r'/opt/python/cp\d+-cp\d+/lib/python\d+\.\d+/site-packages')


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print('usage: fix_cmake_paths.py VENV', file=sys.stderr)
        return 2
    venv = Path(argv[1]).resolve()
    include = sysconfig.get_paths()['include']
    site = sysconfig.get_paths()['purelib']
    if not Path(include, 'Python.h').exists():
        print(f'Python headers not found at {include}: install the python3-dev package.',
              file=sys.stderr)
        return 1
    changed = 0
    for path in (venv / 'share').rglob('*.cmake'):
        text = path.read_text(encoding='utf-8', errors='surrogateescape')
        if '/opt/python/' not in text:
            continue
        new = BUILDER_SITE.sub(site, BUILDER_INCLUDE.sub(include, text))
        if new != text:
            path.write_text(new, encoding='utf-8', errors='surrogateescape')
            changed += 1
    print(f'[setup] rewrote {changed} CMake file(s) to {include} and {site}')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv))
