"""What every ``panto`` command shares: the error type, the common options, output checks.

A command raises :class:`CliError` for bad input or a failed run; :func:`panto_sim.cli.main.main`
catches it in one place and prints one line ``panto <command>: error: ...`` on stderr.
"""

from __future__ import annotations

import os

#: Longest piece of user input an error line quotes [characters].
QUOTE_LIMIT = 200


class CliError(Exception):
    """Bad input (exit code 2) or a failed run (``code=1``); the message is one line."""

    def __init__(self, message: str, code: int = 2):
        super().__init__(message)
        self.code = code


def one_line(text, limit: int = 4 * QUOTE_LIMIT) -> str:
    """``text`` on one line, cut to ``limit`` characters (an error never floods the terminal)."""
    text = ' '.join(str(text).split())
    return text if len(text) <= limit else text[:limit - 3] + '...'


def add_params(parser, what: str = 'ROS 2 parameter file of the model') -> None:
    parser.add_argument('--params', metavar='FILE', default=None,
                        help=f'{what} (default: the reference '
                             'panto_sim/config/pantograph.yaml)')


def add_grid(parser, dt_help: str = 'integration step [s]',
             duration_help: str = 'simulated time [s]', source: str = 'the parameter file'):
    parser.add_argument('--dt', type=float, default=None, metavar='S',
                        help=f'{dt_help} (default: {source})')
    parser.add_argument('--duration', type=float, default=None, metavar='S',
                        help=f'{duration_help} (default: {source})')


def add_feedforward(parser, default: str = 'the shipped reference') -> None:
    parser.add_argument('--feedforward', metavar='FILE', default=None,
                        help=f'feedforward t,u file [s, N] (default: {default})')


def check_writable(path: str, what: str = 'output') -> str:
    """Refuse an output file that cannot be written, before any computation.

    Tried for real (permissions say little for root, /proc or a read-only mount): the
    directory is created, the file opened for appending and, if it was new, removed.
    Returns the absolute path.
    """
    path = os.path.abspath(path)
    if os.path.isdir(path):
        raise CliError(f'{what} {path}: is a directory')
    _check_ancestors(os.path.dirname(path), what, path)
    existed = os.path.exists(path)
    try:
        os.makedirs(os.path.dirname(path), exist_ok=True)
        with open(path, 'a', encoding='utf-8'):
            pass
        if not existed:
            os.remove(path)
    except OSError as exc:
        raise CliError(f'{what} {path}: cannot be written ({exc.strerror or exc})') from None
    return path


def _check_ancestors(directory: str, what: str, path: str) -> None:
    """The nearest existing ancestor of ``directory`` must be a directory."""
    probe = directory
    while not os.path.exists(probe) and os.path.dirname(probe) != probe:
        probe = os.path.dirname(probe)
    if not os.path.isdir(probe):
        raise CliError(f'{what} {path}: {probe} is not a directory')


def check_directory(path: str, what: str = 'output directory') -> str:
    """Refuse a directory that cannot be created or written in (absolute path)."""
    import tempfile

    path = os.path.abspath(path)
    if os.path.exists(path) and not os.path.isdir(path):
        raise CliError(f'{what} {path}: exists and is not a directory')
    _check_ancestors(path, what, path)
    try:
        os.makedirs(path, exist_ok=True)
        with tempfile.TemporaryFile(dir=path):
            pass
    except OSError as exc:
        raise CliError(f'{what} {path}: cannot be written ({exc.strerror or exc})') from None
    return path
