#!/usr/bin/env python3
"""Minimal stand-in for the `ros2` command: `ros2 run` and `ros2 pkg`.

ros2cli is not installable from the wheels this workspace uses, so `scripts/lib/env.sh` puts this
file into the venv as `ros2` when no real `ros2` exists. It resolves executables through the ament
index exactly as ros2cli does (``<prefix of PKG>/lib/PKG/EXECUTABLE``) and replaces itself with the
executable, passing every argument (``--ros-args`` included) through. On a full ROS 2 install the
real ``ros2`` takes its place and everything written for this one works unchanged.
"""

import argparse
import os
import shlex
import sys


def _fail(message):
    print(f'error: {message}', file=sys.stderr)
    return 1


def _package_prefix(package):
    from ament_index_python.packages import get_package_prefix, PackageNotFoundError

    try:
        return get_package_prefix(package)
    except (PackageNotFoundError, ValueError):
        return None


def _executables(prefix, package):
    lib_dir = os.path.join(prefix, 'lib', package)
    if not os.path.isdir(lib_dir):
        return []
    return sorted(
        name for name in os.listdir(lib_dir)
        if os.path.isfile(os.path.join(lib_dir, name))
        and os.access(os.path.join(lib_dir, name), os.X_OK)
    )


def _all_packages():
    from ament_index_python.packages import get_packages_with_prefixes

    return get_packages_with_prefixes()


def _no_index_hint():
    if not os.environ.get('AMENT_PREFIX_PATH'):
        return ' (AMENT_PREFIX_PATH is empty: source install/setup.bash first)'
    return ' (is the workspace built and install/setup.bash sourced?)'


def cmd_run(args):
    """Replace this process with PACKAGE's EXECUTABLE, as `ros2 run` does."""
    prefix = _package_prefix(args.package)
    if prefix is None:
        return _fail(f"package '{args.package}' not found{_no_index_hint()}")
    executables = _executables(prefix, args.package)
    if args.executable not in executables:
        choices = ', '.join(executables) or 'none'
        return _fail(f"no executable '{args.executable}' in package '{args.package}' "
                     f'(it has: {choices})')
    path = os.path.join(prefix, 'lib', args.package, args.executable)
    argv = [path, *args.argv]
    if args.prefix:
        argv = [*shlex.split(args.prefix), *argv]
    try:
        os.execvp(argv[0], argv)
    except OSError as error:
        return _fail(f'cannot start {argv[0]}: {error.strerror}')


def cmd_pkg(args):
    """List packages, a package's prefix, or executables."""
    if args.pkg_command == 'list':
        for name in sorted(_all_packages()):
            print(name)
        return 0
    if args.pkg_command == 'prefix':
        prefix = _package_prefix(args.package)
        if prefix is None:
            return _fail(f"package '{args.package}' not found{_no_index_hint()}")
        print(prefix)
        return 0
    packages = [args.package] if args.package else sorted(_all_packages())
    for package in packages:
        prefix = _package_prefix(package)
        if prefix is None:
            return _fail(f"package '{package}' not found{_no_index_hint()}")
        for executable in _executables(prefix, package):
            print(f'{package} {executable}')
    return 0


def build_parser():
    """Return the argument parser of the stand-in."""
    parser = argparse.ArgumentParser(
        prog='ros2',
        description="Stand-in for ros2cli with the `run` and `pkg` verbs (this workspace's "
                    'venv has no ros2cli). A real ROS 2 install replaces it.')
    verbs = parser.add_subparsers(dest='verb', metavar='VERB')
    run = verbs.add_parser('run', help='run an executable of a package',
                           description='Run a package specific executable.')
    run.add_argument('--prefix', help='prefix command, e.g. "gdb -ex run --args"')
    run.add_argument('package', help='package name')
    run.add_argument('executable', help='executable name')
    run.add_argument('argv', nargs=argparse.REMAINDER,
                     help='arguments of the executable, --ros-args included')
    pkg = verbs.add_parser('pkg', help='list packages and their executables')
    pkg_verbs = pkg.add_subparsers(dest='pkg_command', metavar='COMMAND', required=True)
    pkg_verbs.add_parser('list', help='list the packages of the ament index')
    prefix = pkg_verbs.add_parser('prefix', help='print the install prefix of a package')
    prefix.add_argument('package')
    executables = pkg_verbs.add_parser('executables', help='list executables of packages')
    executables.add_argument('package', nargs='?')
    return parser


def main(argv=None):
    """Run the stand-in; return the exit status."""
    argv = sys.argv[1:] if argv is None else argv
    parser = build_parser()
    if argv and argv[0] == 'run':
        # Everything after PACKAGE EXECUTABLE belongs to the executable, `--help` included, so
        # argparse only sees the head of the command line.
        rest, prefix = argv[1:], None
        if rest[:1] == ['--prefix'] and len(rest) > 1:
            prefix, rest = rest[1], rest[2:]
        elif rest and rest[0].startswith('--prefix='):
            prefix, rest = rest[0].split('=', 1)[1], rest[1:]
        if len(rest) < 2 or rest[0].startswith('-'):
            parser.parse_args(['run', *rest[:2]])
        return cmd_run(argparse.Namespace(prefix=prefix, package=rest[0], executable=rest[1],
                                          argv=rest[2:]))
    args = parser.parse_args(argv)
    if args.verb == 'pkg':
        return cmd_pkg(args)
    parser.print_help()
    return 0 if args.verb is None else 2


if __name__ == '__main__':
    sys.exit(main())
