"""``panto simulate``: offline run of the model to a CSV file (one row per step)."""

from __future__ import annotations

import os

NAME = 'simulate'
HELP = 'integrate the model offline (RK4 + coordinate partitioning) and write a CSV'


def register(subparsers):
    parser = subparsers.add_parser(NAME, help=HELP, description=HELP)
    parser.add_argument('--params', metavar='FILE', default=None,
                        help='ROS 2 parameter file (default: the reference '
                             'panto_sim/config/pantograph.yaml)')
    parser.add_argument('--dt', type=float, default=None, metavar='S',
                        help='integration step [s] (default: dt of the parameter file)')
    parser.add_argument('--duration', type=float, default=None, metavar='S',
                        help='simulated time [s] (default: duration of the parameter file)')
    parser.add_argument('--feedforward', metavar='FILE', default=None,
                        help='t,u CSV of the control force [N] applied with zero-order hold')
    parser.add_argument('--out', metavar='RUN.csv', required=True, help='output CSV')
    parser.set_defaults(func=run)
    return parser


class CliError(Exception):
    """Bad input: printed as one line, exit code 2."""


def run_simulation(args):
    """Load inputs, integrate, return the Trajectory (raises CliError on bad input)."""
    import numpy as np

    from .feedforward_file import FeedforwardFileError, read_feedforward
    from .integrator import SimulationError, simulate
    from .params import ParameterError, load_parameters

    try:
        params = load_parameters(args.params, dt=args.dt, duration=args.duration)
    except ParameterError as exc:
        raise CliError(str(exc)) from None
    steps = params.steps
    u = np.zeros(steps)
    if args.feedforward:
        try:
            feedforward = read_feedforward(args.feedforward)
            feedforward.check_fits(params.dt, params.duration)
        except FeedforwardFileError as exc:
            raise CliError(str(exc)) from None
        u = feedforward.u[:steps].copy()
    try:
        return simulate(params, u=u)
    except SimulationError as exc:
        raise CliError(str(exc)) from None


def run(args):
    from .params import default_parameter_file

    try:
        trajectory = run_simulation(args)
    except CliError as exc:
        print(f'panto simulate: error: {exc}')
        return 2
    out_dir = os.path.dirname(os.path.abspath(args.out))
    os.makedirs(out_dir, exist_ok=True)
    trajectory.write_csv(args.out)
    force = trajectory.contact_force
    print(f'wrote {args.out}: {len(trajectory.t)} rows, dt = {trajectory.t[1]:g} s; '
          f'contact force mean {force.mean():.3f} N, std {force.std():.3f} N; '
          f'max constraint violation {trajectory.constraint_pos.max():.1e} m '
          f'(parameters: {args.params or default_parameter_file()})')
    return 0
