"""``feedforward``: the offline feedforward file played into the plant, each control value held
over its interval (:meth:`panto_sim.formats.feedforward.Feedforward.held`).

The node (``panto_control feedforward``) publishes it on ``/clock`` ticks, ``lookahead``
steps ahead; the offline closed loop plays the same values. One registration for both.
"""

from __future__ import annotations

import os

from panto_control.controllers.registry import ControllerType
from panto_control.ocp.files import reference_feedforward_file
from panto_sim.formats.feedforward import read_feedforward
from panto_sim.hil.graph import ControllerSpec


class FeedforwardPlayer:
    """Plays an offline u(t): each control value held over its control_dt / dt plant steps
    (:meth:`Feedforward.held`, the feedforward node's rule; FeedforwardFileError unless the
    grids divide and the file covers the run)."""

    def __init__(self, feedforward, dt: float, steps: int):
        self.u = feedforward.held(dt, steps)

    def command(self, k, t, force, state):
        return float(self.u[k])


def feedforward_path(cfg) -> str:
    """The feedforward file of a run: the given one or the shipped reference."""
    return os.path.abspath(cfg.feedforward_file) if cfg.feedforward_file \
        else reference_feedforward_file()


def _check_run(cfg, params) -> None:
    read_feedforward(feedforward_path(cfg)).check_fits(params.dt, params.duration)


def _file(settings):
    return read_feedforward(settings['file'] or reference_feedforward_file())


def _build(context, settings):
    return FeedforwardPlayer(_file(settings), context.dt, context.steps)


def _check(settings, dt, duration):
    _file(settings).check_fits(dt, duration)


CONTROLLER = ControllerSpec(
    name='feedforward', package='panto_control', executable='feedforward', clock_driven=True,
    parameters=lambda cfg: {'feedforward_file': feedforward_path(cfg)},
    attachment=feedforward_path, check=_check_run, realtime_priority=True,
    publishes_ahead=True,
    loop=ControllerType('feedforward', _build, 'the offline feedforward file held on its grid',
                        settings={'file': ''}, file_settings=('file',), check=_check))
