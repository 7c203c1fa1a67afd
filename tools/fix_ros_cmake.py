"""Rewrite the ROS wheels' CMake export files to this venv's Python and numpy include dirs.

The ros-jazzy-* wheels were built on a host with Python in /opt/python/cp311-cp311; their
``share/<pkg>/cmake/*.cmake`` files still name its include directories, which makes CMake's
generate step fail when skillblend_msgs is built. Idempotent; exits 1 if any reference is left.

Usage: python tools/fix_ros_cmake.py <venv prefix>
"""
import pathlib
import re
import sys
import sysconfig

import numpy

BUILD_HOST = re.compile(
    r'/opt/python/cp311-cp311/(include/python3\.11|lib/python3\.11/site-packages/numpy/_core/include)'
)


def _replacement(match):
    if match.group(1).startswith('include'):
        return sysconfig.get_paths()['include']
    return numpy.get_include()


def main(argv):
    prefix = pathlib.Path(argv[1] if len(argv) > 1 else sys.prefix)
    changed = 0
    left = []
    for path in sorted(prefix.glob('share/*/cmake/*.cmake')):
        text = path.read_text()
        if '/opt/python' not in text:
            continue
        new = BUILD_HOST.sub(_replacement, text)
        if new != text:
            path.write_text(new)
            changed += 1
        if '/opt/python' in new:
            left.append(str(path))
    if left:
        print('fix_ros_cmake: unhandled /opt/python references remain in:\n  ' + '\n  '.join(left), file=sys.stderr)
        return 1
    print(f'fix_ros_cmake: rewrote {changed} CMake file(s) under {prefix}')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv))
