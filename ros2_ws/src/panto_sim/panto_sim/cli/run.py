"""``panto run``: the hardware-in-the-loop node set as separate processes."""

from __future__ import annotations

from panto_sim.cli.common import CliError, add_feedforward, add_grid, add_params

NAME = 'run'
ORDER = 40
HELP = 'run simulator, catenary and a controller as ROS 2 nodes (lockstep or realtime)'


def register(subparsers):
    parser = subparsers.add_parser(NAME, help=HELP, description=HELP)
    parser.add_argument('--mode', choices=('lockstep', 'realtime'), default='lockstep',
                        help='lockstep: the plant waits for every input (deterministic); '
                             'realtime: paced to the wall clock (default: %(default)s)')
    parser.add_argument('--controller', choices=('none', 'feedforward', 'pid', 'external'),
                        default='none', help='external: start all but the controller '
                                             '(default: %(default)s)')
    add_grid(parser)
    add_params(parser)
    add_feedforward(parser)
    parser.add_argument('--record', metavar='DIR', default=None,
                        help='record the run to DIR/<name>.mcap')
    parser.add_argument('--name', default=None,
                        help='recording name without .mcap (default: run_<mode>_<controller>_<date>_<time>)')
    parser.add_argument('--rtf', type=float, default=1.0,
                        help='realtime mode: real-time factor (default 1.0)')
    parser.add_argument('--rt-priority', type=int, default=0, metavar='N',
                        help='realtime mode: SCHED_FIFO priority 1-99 of the simulator '
                             '(needs root/CAP_SYS_NICE; default 0 = normal scheduling)')
    parser.add_argument('--timeout-policy', choices=('hold', 'zero', 'stop'), default='hold',
                        help='lockstep: what a missing input does (default hold)')
    parser.add_argument('--command-timeout', type=float, default=1.0, metavar='S',
                        help='lockstep: wait for a command this long [s]; realtime: a held '
                             'command older than this counts as missed (default 1)')
    parser.add_argument('--startup-timeout', type=float, default=None, metavar='S',
                        help='wait for peers at start [s] (default 30; external 300)')
    parser.add_argument('--domain-id', type=int, default=None,
                        help='ROS_DOMAIN_ID (default: $ROS_DOMAIN_ID, else random 100-200)')
    parser.add_argument('--network', action='store_true',
                        help='discover peers on the network, not only on localhost')
    parser.set_defaults(func=run)
    return parser


def config_from_args(args):
    from panto_sim.hil.orchestrate import RunConfig
    startup = args.startup_timeout
    if startup is None:
        startup = 300.0 if args.controller == 'external' else 30.0
    return RunConfig(mode=args.mode, controller=args.controller, params_file=args.params,
                     dt=args.dt, duration=args.duration, feedforward_file=args.feedforward,
                     record_dir=args.record, record_name=args.name,
                     real_time_factor=args.rtf, realtime_priority=args.rt_priority,
                     timeout_policy=args.timeout_policy,
                     command_timeout=args.command_timeout, startup_timeout=startup,
                     domain_id=args.domain_id, network=args.network)


def validate(cfg):
    """Check the inputs before any process starts (one clear error)."""
    from panto_sim.formats.feedforward import read_feedforward
    from panto_sim.model.params import load_parameters
    params = load_parameters(cfg.params_file, dt=cfg.dt, duration=cfg.duration)
    if cfg.controller == 'feedforward':
        from panto_sim.hil.orchestrate import feedforward_path
        read_feedforward(feedforward_path(cfg)).check_fits(params.dt, params.duration)
    return params


def run(args):
    from panto_sim.hil.orchestrate import OrchestrationError
    from panto_sim.hil.orchestrate import run as run_nodes
    cfg = config_from_args(args)
    try:
        params = validate(cfg)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    print(f'panto run: {cfg.mode}, controller {cfg.controller}, {params.steps} steps of '
          f'{params.dt:g} s')
    try:
        result = run_nodes(cfg)
    except OrchestrationError as exc:
        raise CliError(str(exc), code=1) from None
    print(f'panto run: done in {result.wall_time:.2f} s wall (ROS_DOMAIN_ID '
          f'{result.domain_id}); logs in {result.log_dir}'
          + (f'; recording {result.recording}' if result.recording else ''))
    if result.recording:
        check_recording(result.recording)
    return 0


def check_recording(path):
    """Warn about every missing step of the finished recording; CliError (1) if any."""
    import sys

    from panto_sim.recording.integrity import gap_report
    from panto_sim.recording.reader import RunFileError
    try:
        lines = gap_report(path)
    except RunFileError as exc:
        raise CliError(f'the recording is unusable: {exc}', code=1) from None
    for line in lines:
        print(f'panto run: warning: {line}', file=sys.stderr)
    if lines:
        raise CliError(f'the recording {path} is incomplete (see the warnings above)', code=1)
