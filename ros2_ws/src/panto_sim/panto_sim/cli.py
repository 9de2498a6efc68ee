"""panto command line: ``scripts/panto <command> [options]``.

A small dispatcher.  Each command lives in its own module, listed in :data:`COMMAND_MODULES`,
which defines

* ``register(subparsers)``: add its parser(s) with ``subparsers.add_parser(...)`` and set
  ``parser.set_defaults(func=run)``;
* ``run(args) -> int``: do the work and return the process exit code.

Every command module is imported to build the help text, so keep heavy imports (rclpy, numba,
the model) inside ``run``.  To add a command, write ``panto_sim/cli_<name>.py`` and append its
module name to :data:`COMMAND_MODULES`.
"""

import argparse
import importlib
import sys

#: Modules providing the commands, in the order they are listed by ``panto --help``.
COMMAND_MODULES = (
    'panto_sim.cli_study',
    'panto_sim.cli_smoke',
    'panto_sim.cli_simulate',
    'panto_sim.cli_run',
    'panto_sim.cli_replay',
    'panto_sim.cli_resimulate',
    'panto_sim.cli_rrd',
    'panto_sim.cli_report',
    'panto_sim.cli_recover',
    'panto_control.cli_optimize',
    'panto_control.cli_compare',
)


#: Packages whose commands are optional: panto_control depends on panto_sim, not the
#: reverse, so its commands are offered only when it is installed.
OPTIONAL_PACKAGES = ('panto_control',)


def build_parser():
    """The ``panto`` argument parser with every registered command."""
    parser = argparse.ArgumentParser(
        prog='panto',
        description='panto: ROS 2 simulation of a railway pantograph/catenary system.')
    subparsers = parser.add_subparsers(dest='command', metavar='<command>')
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name not in OPTIONAL_PACKAGES:
                raise
            continue
        module.register(subparsers)
    return parser


def main(argv=None):
    """Entry point; returns the exit code (help and 0 when no command is given)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    func = getattr(args, 'func', None)
    if func is None:
        parser.print_help()
        return 0
    return int(func(args) or 0)


if __name__ == '__main__':
    sys.exit(main())
