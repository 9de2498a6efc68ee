"""``panto report RUN.mcap [--baseline OTHER.mcap]``: contact-force statistics of a run.

Prints mean, standard deviation (population), min, max, mean -/+ 3 sigma and the share of
time with F >= 0 of the recorded contact force, on the recorded grid and on the continuous
record (the run's own steps if dt <= 2 ms, else a re-simulation of the recorded u at 2 ms);
with a baseline (the uncontrolled run) also the changes of the paper's eq. (93) next to the
paper's Table 2.  Writes PNG plots of F(t)
and of its histogram next to RUN.mcap.  Exit code 2 on a bad file.
"""

from __future__ import annotations

from panto_sim.cli.common import CliError

NAME = 'report'
ORDER = 80
HELP = 'contact-force statistics of a recorded run (and eq. (93) against a baseline)'


def register(subparsers):
    parser = subparsers.add_parser(NAME, help=HELP, description=__doc__.split('\n\n')[0])
    parser.add_argument('run', metavar='RUN.mcap', help='recorded run (the controlled one)')
    parser.add_argument('--baseline', metavar='OTHER.mcap', default=None,
                        help='uncontrolled run to compare with (eq. (93), Table 2)')
    parser.add_argument('--no-plots', action='store_true', help='do not write PNG plots')
    parser.set_defaults(func=run)
    return parser


def _label(run_file, default):
    controller = run_file.run_metadata().get('controller')
    return f'{default} ({controller})' if controller else default


def run(args):
    from panto_sim.recording.reader import RunFileError, open_run
    from panto_sim.report.continuous import run_figures
    from panto_sim.report.stats import format_comparison, format_stats, plot_stem, write_plots

    try:
        main_run = open_run(args.run)
        force = main_run.contact_force()
        baseline = open_run(args.baseline) if args.baseline else None
        base_force = baseline.contact_force() if baseline is not None else None
        stats, cont = run_figures(main_run, force)          # recorded grid, continuous
        base_stats, base_cont = run_figures(baseline, base_force) if baseline else (None, None)
    except RunFileError as exc:
        raise CliError(str(exc)) from None
    lines = format_stats(f'{args.run}', stats)
    lines += format_stats(f'{args.run}', cont) if cont else []
    runs = [(_label(main_run, 'run'), force['t'], force['force'])]
    if baseline is not None:
        lines = format_stats(f'{args.baseline} (baseline)', base_stats) + (
            format_stats(f'{args.baseline} (baseline)', base_cont) if base_cont else []) + lines
        lines += ['', 'eq. (93) against the baseline, next to the paper\'s Table 2:']
        lines += format_comparison(base_stats, stats)
        if cont and base_cont:
            lines += format_comparison(base_cont, cont)
        runs.insert(0, (_label(baseline, 'baseline'), base_force['t'], base_force['force']))
    print('\n'.join(lines))
    if not args.no_plots:
        try:
            paths = write_plots(plot_stem(args.run, args.baseline), runs)
        except OSError as exc:
            raise CliError(f'cannot write the plots: {exc}') from None
        print('plots: ' + ', '.join(paths))
    return 0
