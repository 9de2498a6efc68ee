"""``panto resimulate RUN.mcap``: re-run a recorded run offline and compare contact forces.

See :mod:`panto_sim.recording.resimulate` for what is taken from the recording.  Exit code 1
if max |dF| exceeds the tolerance (lockstep runs; default 1e-9 N), 2 on a bad file.
"""

from __future__ import annotations

from panto_sim.cli.common import CliError

NAME = 'resimulate'
ORDER = 60
HELP = 're-run a recorded run from its parameters and commands; compare the contact force'
DEFAULT_TOLERANCE = 1e-9  # [N]


def register(subparsers):
    parser = subparsers.add_parser(NAME, help=HELP, description=__doc__.split('\n\n')[0])
    parser.add_argument('run', metavar='RUN.mcap', help='recorded run')
    parser.add_argument('--tolerance', type=float, default=DEFAULT_TOLERANCE, metavar='N',
                        help='max |dF| [N] accepted (default: %(default)g; lockstep runs)')
    parser.set_defaults(func=run)
    return parser


def run(args):
    from panto_sim.recording.reader import RunFileError
    from panto_sim.recording.resimulate import resimulate

    try:
        max_delta, compared, mode, notes = resimulate(args.run)
    except RunFileError as exc:
        raise CliError(str(exc)) from None
    print(f'resimulated {args.run} ({mode}): {compared} steps compared; '
          f'max |dF| = {max_delta:.3e} N (tolerance {args.tolerance:g} N)')
    for note in notes:
        print(f'  {note}')
    if max_delta > args.tolerance:
        raise CliError('FAILED: the recorded contact force is not reproduced'
                       + ('' if mode == 'lockstep' else f' (a {mode} run is not expected to be '
                          f'bit-reproducible)'), code=1)
    print('OK: the recording is reproduced')
    return 0
