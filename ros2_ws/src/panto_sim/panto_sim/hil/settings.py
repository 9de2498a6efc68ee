"""Settings of the HIL plant (the simulator node's parameters), declared once as data.

The simulator node declares each :data:`PLANT_SETTINGS` entry as a ROS parameter with its
description, unit, range and read-only flag; the ROS-free plant loop reads them as a
:class:`PlantSettings`.  ``panto run`` and the launch file pass them by name.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

from panto_sim.hil.core import LIMIT_POLICIES, LIMIT_SATURATE, MODES, POLICY_HOLD, \
    TIMEOUT_POLICIES


@dataclass(frozen=True)
class Setting:
    """One node setting: default (its type is the parameter's), meaning with unit, rules."""

    name: str
    default: object
    description: str
    read_only: bool = True
    float_range: tuple | None = None
    int_range: tuple | None = None
    choices: tuple | None = None


PLANT_SETTINGS = (
    Setting('mode', 'lockstep', 'lockstep: wait for every input (deterministic); realtime: '
            'pace to the wall clock with the newest inputs', choices=MODES),
    Setting('real_time_factor', 1.0, 'realtime mode: simulated seconds per wall-clock '
            'second [-]', read_only=False, float_range=(1e-3, 1e3)),
    Setting('command_timeout', 1.0, 'lockstep: wall time to wait for the command of a step '
            'before timeout_policy applies; realtime: age in simulation time after which the '
            'held command counts as missed [s]', read_only=False, float_range=(0.0, 3600.0)),
    Setting('support_timeout', 1.0, 'lockstep: wall time to wait for the support sample of a '
            'step before timeout_policy applies [s]', read_only=False,
            float_range=(0.0, 3600.0)),
    Setting('timeout_policy', POLICY_HOLD, 'lockstep input timeout: hold the last value, use '
            'zero, or stop the run with an error', read_only=False, choices=TIMEOUT_POLICIES),
    Setting('expect_command', False, 'lockstep: wait for a command every step from the start '
            '(a controller is part of the run)'),
    Setting('startup_timeout', 30.0, 'wall time to wait at start for the catenary, the '
            'expected controller and subscribers [s]', float_range=(0.0, 3600.0)),
    Setting('wait_for_subscribers', 0, 'number of /pantograph/state subscribers (e.g. a '
            'recorder) to wait for before the first step [-]', int_range=(0, 1000)),
    Setting('u_max', 1000.0, 'actuator force limit |u| <= u_max [N]', float_range=(0.0, 1e9)),
    Setting('command_limit_policy', LIMIT_SATURATE, 'commands beyond u_max: saturate to '
            '+-u_max or reject (treated as missing)', choices=LIMIT_POLICIES),
    Setting('deadline_tolerance', 0.001, 'realtime: a step published later than this after '
            'its deadline is a deadline miss [s]', read_only=False, float_range=(0.0, 10.0)),
    Setting('realtime_priority', 0, 'realtime mode: SCHED_FIFO priority of this process '
            '(1-99; needs CAP_SYS_NICE; 0 = normal scheduling) [-]', int_range=(0, 99)),
    Setting('command_publishers', -1, 'number of /pantograph/command publishers of the run '
            '(panto run sets 0 or 1): a command in a run without controller, or two different '
            'commands for one step, are cross-talk and stop the run; -1 = any [-]',
            int_range=(-1, 100)),
)
SETTINGS_BY_NAME = {s.name: s for s in PLANT_SETTINGS}
#: Settings that may change while running (all others are read-only).
RUNTIME_SETTINGS = tuple(s.name for s in PLANT_SETTINGS if not s.read_only)


@dataclass
class PlantSettings:
    """The values of :data:`PLANT_SETTINGS` (defaults as declared there)."""

    mode: str = SETTINGS_BY_NAME['mode'].default
    real_time_factor: float = SETTINGS_BY_NAME['real_time_factor'].default
    command_timeout: float = SETTINGS_BY_NAME['command_timeout'].default
    support_timeout: float = SETTINGS_BY_NAME['support_timeout'].default
    timeout_policy: str = SETTINGS_BY_NAME['timeout_policy'].default
    expect_command: bool = SETTINGS_BY_NAME['expect_command'].default
    startup_timeout: float = SETTINGS_BY_NAME['startup_timeout'].default
    wait_for_subscribers: int = SETTINGS_BY_NAME['wait_for_subscribers'].default
    u_max: float = SETTINGS_BY_NAME['u_max'].default
    command_limit_policy: str = SETTINGS_BY_NAME['command_limit_policy'].default
    deadline_tolerance: float = SETTINGS_BY_NAME['deadline_tolerance'].default
    realtime_priority: int = SETTINGS_BY_NAME['realtime_priority'].default
    command_publishers: int = SETTINGS_BY_NAME['command_publishers'].default

    def __post_init__(self):
        names = {f.name for f in fields(self)}
        if names != set(SETTINGS_BY_NAME):           # the two lists cannot drift apart
            raise AssertionError(f'PlantSettings and PLANT_SETTINGS differ: '
                                 f'{sorted(names ^ set(SETTINGS_BY_NAME))}')
        for name in ('mode', 'timeout_policy', 'command_limit_policy'):
            choices = SETTINGS_BY_NAME[name].choices
            if getattr(self, name) not in choices:
                raise ValueError(f'setting {name!r} = {getattr(self, name)!r}: must be one of '
                                 f'{", ".join(choices)}')
