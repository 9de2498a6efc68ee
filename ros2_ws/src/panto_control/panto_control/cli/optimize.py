"""``panto optimize``: adjoint-based optimal feedforward (paper Sect. 5.2 and 6.4) to a file."""

from __future__ import annotations

import sys

from panto_sim.cli.common import CliError, add_grid, add_params

NAME = 'optimize'
ORDER = 95
HELP = ('compute the optimal feedforward u*(t) by the adjoint method (nonlinear CG) and write '
        'it as a t,u feedforward file')


def register(subparsers):
    parser = subparsers.add_parser(NAME, help=HELP, description=HELP)
    add_params(parser)
    parser.add_argument('--config', metavar='FILE', default=None,
                        help='feedforward problem/optimizer YAML (default: '
                             'panto_control/config/feedforward.yaml)')
    add_grid(parser, dt_help='integration and control step [s]', duration_help='horizon T [s]',
             source='from --config')
    parser.add_argument('--max-iter', type=int, default=None, metavar='N',
                        help='conjugate-gradient iteration limit (default: from --config)')
    parser.add_argument('--out', metavar='FEEDFORWARD.csv', required=True,
                        help='output feedforward file; the cost history is written next to '
                             'it as <stem>_history.csv')
    parser.add_argument('--no-progress', action='store_true',
                        help='no progress bar (default: shown on a terminal)')
    parser.set_defaults(func=run)
    return parser


def _load(args):
    from panto_sim.model.params import ParameterError, default_parameter_file, load_parameters

    from panto_control.ocp.config import ConfigError, default_config_file, load_config

    try:
        config = load_config(args.config, dt=args.dt, horizon=args.duration,
                             max_iter=args.max_iter)
    except ConfigError as exc:
        raise CliError(str(exc)) from None
    try:
        params = load_parameters(args.params)
    except ParameterError as exc:
        raise CliError(str(exc)) from None
    return (params, config, args.params or default_parameter_file(),
            args.config or default_config_file())


def run(args):
    params, config, params_source, config_source = _load(args)
    from panto_sim.model.integrator import SimulationError

    from panto_control.ocp.design import optimize_feedforward, write_design

    print(f'optimizing the feedforward: T = {config.horizon:g} s, dt = {config.dt:g} s '
          f'({config.steps} controls), CG {config.optimizer.variant}, quadrature '
          f'{config.quadrature}, projection {"on" if config.projection else "off"} '
          f'(parameters {params.digest()})')
    try:
        design = optimize_feedforward(params, config,
                                      progress=False if args.no_progress else None)
    except SimulationError as exc:
        raise CliError(str(exc)) from None
    try:
        path, hist = write_design(design, args.out, params_source, config_source)
    except OSError as exc:
        raise CliError(f'cannot write {args.out!r}: {exc.strerror or exc}') from None
    res = design.result
    print(f'{"converged" if res.converged else "NOT converged"} after {res.iterations} '
          f'iterations ({res.message}); {res.wall_time:.2f} s, '
          f'{res.gradient_evaluations} gradients, {res.cost_evaluations} line-search costs')
    print(f'cost J: {design.initial["J"]:.4f} -> {res.cost:.4f}; |G|: '
          f'{res.history[0]["grad_norm"]:.3e} -> {res.grad_norm:.3e}')
    print(f'contact force mean {design.initial["F_mean"]:.3f} -> {design.final["F_mean"]:.3f}'
          f' N (mu_F = {100 * design.mean_change:.3f} %), std '
          f'{design.initial["F_std"]:.3f} -> {design.final["F_std"]:.3f} N '
          f'(lambda_F = {100 * design.std_reduction:.3f} %)')
    print(f'wrote {path} ({config.steps} rows) and {hist} ({len(res.history)} rows)')
    if not res.converged:
        hint = ('raise --max-iter' if res.iterations >= config.optimizer.max_iter else
                'the file holds the best iterate found')
        print(f'panto {NAME}: warning: the optimization did not converge ({res.message}); '
              f'{hint}', file=sys.stderr)
    return 0
