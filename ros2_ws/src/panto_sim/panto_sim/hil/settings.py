"""Settings of the HIL plant (the simulator node's parameters), declared once as data.

The simulator node declares each :data:`PLANT_SETTINGS` entry as a ROS parameter with its
description, unit, range and read-only flag; the ROS-free plant loop reads them as a
:class:`PlantSettings`.  ``panto run`` and the launch file pass them by name.
"""

from __future__ import annotations

from dataclasses import dataclass, field, make_dataclass

from panto_sim.catenary.runs import BILATERAL, CONTACT_LAWS
from panto_sim.hil.commands import LIMIT_POLICIES, LIMIT_SATURATE
from panto_sim.model.params import PantographParameters
from panto_sim.model.uplift import UpliftParameters

#: Timeout policies of lockstep mode (parameter ``timeout_policy``).
POLICY_HOLD = 'hold'      # keep the last valid command / support sample and go on
POLICY_ZERO = 'zero'      # use u = 0 (commands) / the analytic-free zero support (s = 0)
POLICY_STOP = 'stop'      # stop the run with an error
TIMEOUT_POLICIES = (POLICY_HOLD, POLICY_ZERO, POLICY_STOP)

#: Run modes (parameter ``mode``).
MODES = ('lockstep', 'realtime')

_UPLIFT = UpliftParameters()       # the actuator's defaults (lag and limits)


@dataclass(frozen=True)
class Setting:
    """One node parameter: default (its type is the parameter's), meaning, unit, rules.

    ``default_from`` names where the node takes the default at start instead (e.g. its
    ``config_file``); ``default`` then only gives the type.
    """

    name: str
    default: object
    description: str
    unit: str = ''
    read_only: bool = True
    float_range: tuple | None = None
    int_range: tuple | None = None
    choices: tuple | None = None
    default_from: str = ''

    @property
    def text(self) -> str:
        """The description with its unit, as ``ros2 param describe`` shows it."""
        return f'{self.description} [{self.unit}]' if self.unit else self.description


#: ``NodeParameters.model`` of a node that takes every model parameter.
ALL_MODEL_PARAMETERS = ('*',)


@dataclass(frozen=True)
class NodeParameters:
    """Every parameter of one node, as data: the node declares from it, the docs' table of the
    node is generated from it (``docs/parameters.md``).

    ``model``: the model parameters the node takes (names of
    :class:`panto_sim.model.params.PantographParameters`, read-only, defaults from
    ``config/pantograph.yaml``; :data:`ALL_MODEL_PARAMETERS` for all of them);
    ``settings``: its own :class:`Setting` entries; ``strict``: names no panto node knows
    are refused (a typo in a parameter file).
    """

    node: str
    settings: tuple = ()
    model: tuple = ()
    strict: bool = True
    summary: str = ''

    def names(self) -> tuple:
        """The setting names (the model parameters apart)."""
        return tuple(s.name for s in self.settings)

    def model_names(self) -> tuple:
        if self.model == ALL_MODEL_PARAMETERS:
            return tuple(PantographParameters.names())
        return tuple(self.model)

    def __getitem__(self, name: str) -> Setting:
        for setting in self.settings:
            if setting.name == name:
                return setting
        raise KeyError(name)


#: The catenary of a run (the simulator's and the catenary node's setting).
CATENARY_SETTING = Setting(
    'catenary', 'eq1', 'the catenary: eq1 (the prescribed support of eq. (1), from '
    '/catenary/support) or elastic[:FILE] (the FE line of FILE, default the reference preset, '
    'coupled both ways through /catenary/contact and /contact_force)')

PLANT_SETTINGS = (
    Setting('mode', 'lockstep', 'lockstep: wait for every input (deterministic); realtime: '
            'pace to the wall clock with the newest inputs', choices=MODES),
    Setting('real_time_factor', 1.0, 'realtime mode: simulated seconds per wall-clock '
            'second', '-', read_only=False, float_range=(1e-3, 1e3)),
    Setting('command_timeout', 1.0, 'lockstep: wall time to wait for the command of a step '
            'before timeout_policy applies; realtime: age in simulation time after which the '
            'held command counts as missed', 's', read_only=False, float_range=(0.0, 3600.0)),
    Setting('support_timeout', 1.0, 'lockstep: wall time to wait for the support sample of a '
            'step before timeout_policy applies', 's', read_only=False,
            float_range=(0.0, 3600.0)),
    Setting('timeout_policy', POLICY_HOLD, 'lockstep input timeout: hold the last value, use '
            'zero, or stop the run with an error (realtime on the elastic line: stop waits '
            'for a late prediction, the others roll it forward)', read_only=False,
            choices=TIMEOUT_POLICIES),
    Setting('expect_command', False, 'lockstep: wait for a command every step from the start '
            '(a controller is part of the run)'),
    Setting('startup_timeout', 30.0, 'wall time to wait at start for the catenary, the '
            'expected controller and subscribers', 's', float_range=(0.0, 3600.0)),
    Setting('wait_for_subscribers', 0, 'number of /pantograph/state subscribers (e.g. a '
            'recorder) to wait for before the first step', '-', int_range=(0, 1000)),
    Setting('u_max', 1000.0, 'actuator force limit |u| <= u_max', 'N', float_range=(0.0, 1e9)),
    Setting('command_limit_policy', LIMIT_SATURATE, 'commands beyond u_max: saturate to '
            '+-u_max or reject (treated as missing)', choices=LIMIT_POLICIES),
    Setting('deadline_tolerance', 0.001, 'realtime: a step published later than this after '
            'its deadline is a deadline miss', 's', read_only=False, float_range=(0.0, 10.0)),
    Setting('realtime_priority', 0, 'realtime mode: SCHED_FIFO priority of this process '
            '(1-99; needs CAP_SYS_NICE; 0 = normal scheduling)', '-', int_range=(0, 99)),
    Setting('uplift_tau', _UPLIFT.tau, 'time constant of the pneumatic uplift\'s first-order '
            'lag, for commanded uplift (/pantograph/uplift)', 's',
            float_range=(1e-3, 100.0)),
    Setting('uplift_min', _UPLIFT.p_min, 'lowest commanded uplift force', 'N',
            float_range=(0.0, 1e6)),
    Setting('uplift_max', _UPLIFT.p_max, 'highest commanded uplift force', 'N',
            float_range=(0.0, 1e6)),
    CATENARY_SETTING,
    Setting('contact_law', BILATERAL, 'contact on the elastic line: bilateral (eq. (88)) or '
            'unilateral (contact while F > 0, free flight with F = 0 otherwise)',
            choices=CONTACT_LAWS),
    Setting('command_publishers', -1, 'number of /pantograph/command publishers of the run '
            '(panto run sets 0 or 1): a command in a run without controller, or two different '
            'commands for one step, are cross-talk and stop the run; -1 = any', '-',
            int_range=(-1, 100)),
)
#: The simulator node's parameters.
SIMULATOR = NodeParameters('simulator', PLANT_SETTINGS, ALL_MODEL_PARAMETERS,
                           summary='the plant (see hil.md)')
SETTINGS_BY_NAME = {s.name: s for s in PLANT_SETTINGS}
#: The setting of the nodes that feed the plant (catenary, controllers): starved by
#: CPU-bound neighbours, they stall a SCHED_FIFO simulator (docs/benchmarks.md).
PEER_PRIORITY = Setting('realtime_priority', 0, 'SCHED_FIFO priority of every thread of this '
                        'node (1-99; needs CAP_SYS_NICE; 0 = normal scheduling); a realtime '
                        'panto run gives the nodes that feed the plant the simulator\'s '
                        'priority minus 1', '-', int_range=(0, 99))
#: The settings of the nodes that publish ahead of the clock: their own thread at normal
#: scheduling, but a larger share of a busy core than CPU-bound neighbours, and their
#: middleware's threads SCHED_FIFO (hil/realtime.py: SCHED_FIFO is a budget; the shared-memory
#: transport's port mutex has no priority inheritance).
PEER_NICE = Setting('nice', 0, 'nice value of this node\'s threads under normal scheduling '
                    '(with a middleware_priority its own thread\'s; negative needs '
                    'CAP_SYS_NICE; ignored with a realtime_priority); a realtime panto run on '
                    'the elastic line gives a feedforward -10 instead of a SCHED_FIFO '
                    'priority', '-', int_range=(-20, 19))
PEER_MIDDLEWARE = Setting('middleware_priority', 0, 'SCHED_FIFO priority of the middleware\'s '
                          'threads (DDS receive, event and watchdog threads) while the node\'s '
                          'own thread keeps normal scheduling at its nice value (1-99; needs '
                          'CAP_SYS_NICE; 0 = as the node\'s thread; ignored with a '
                          'realtime_priority); a realtime panto run on the elastic line gives '
                          'a feedforward the simulator\'s priority minus 1', '-',
                          int_range=(0, 99))
#: Settings that may change while running (all others are read-only).
RUNTIME_SETTINGS = tuple(s.name for s in PLANT_SETTINGS if not s.read_only)


def _check_choices(settings) -> None:
    for setting in PLANT_SETTINGS:
        value = getattr(settings, setting.name)
        if setting.choices and value not in setting.choices:
            raise ValueError(f'setting {setting.name!r} = {value!r}: must be one of '
                             f'{", ".join(setting.choices)}')


#: The values of :data:`PLANT_SETTINGS` as one object (fields, types and defaults from there).
PlantSettings = make_dataclass(
    'PlantSettings', [(s.name, type(s.default), field(default=s.default))
                      for s in PLANT_SETTINGS],
    namespace={'__post_init__': _check_choices,
               '__doc__': 'The simulator settings (see PLANT_SETTINGS for each meaning).',
               '__module__': __name__})


# ------------------------------------------------------------------ the docs' tables
def _cell(value) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(f'"{v}"' for v in value) + ']'
    if isinstance(value, str):
        return f'`{value}`' if value else '""'
    return f'{value:g}' if isinstance(value, float) else str(value)


def _rules(setting: Setting) -> str:
    if setting.choices:
        return ' / '.join(f'`{c}`' for c in setting.choices)
    bounds = setting.float_range or setting.int_range
    return f'{_cell(bounds[0])} .. {_cell(bounds[1])}' if bounds else ''


_TYPE_NAMES = {bool: 'bool', int: 'int', float: 'double', str: 'string', tuple: 'string[]',
               list: 'string[]'}


def parameter_table(spec: NodeParameters) -> str:
    """The Markdown section of one node: its settings, then the model parameters it takes."""
    lines = [f'## `{spec.node}`', '']
    if spec.summary:
        lines += [spec.summary[0].upper() + spec.summary[1:] + '.', '']
    if spec.settings:
        lines += ['| parameter | type | default | unit | range | read-only | meaning |',
                  '|---|---|---|---|---|---|---|']
        for s in spec.settings:
            default = s.default_from or _cell(s.default)
            lines.append(f'| `{s.name}` | {_TYPE_NAMES[type(s.default)]} | {default} | '
                         f'{s.unit} | {_rules(s)} | {"yes" if s.read_only else "no"} | '
                         f'{s.description} |')
        lines.append('')
    if spec.model == ALL_MODEL_PARAMETERS:
        lines += ['Model parameters: all of them (read-only; [model.md](model.md)).', '']
    elif spec.model:
        names = ', '.join(f'`{name}`' for name in spec.model_names())
        lines += [f'Model parameters (read-only; [model.md](model.md)): {names}.', '']
    if not spec.strict:
        lines += ['Names of other parameters are ignored (not refused).', '']
    return '\n'.join(lines)


PARAMETERS_PAGE_HEAD = '''# Node parameters

Generated from the parameter data of each node (`NodeParameters` in its module, registered
in the entry-point group `panto.node_parameters`) by `scripts/generate_parameter_docs`; a
test fails when this page and the data differ. Every node refuses a name that no panto node
knows (unless noted), so one `/**` parameter file can serve the whole run. Model parameters
default to `config/pantograph.yaml`; a default "from config_file" is the value of the node's
settings file.
'''


def parameters_page(specs) -> str:
    """``docs/parameters.md``: the head and one section per node, in the order given."""
    return '\n'.join([PARAMETERS_PAGE_HEAD] + [parameter_table(spec) for spec in specs])
