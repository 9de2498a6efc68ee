"""The node graph of a HIL run: which nodes, with which parameters, in which start order.

One description used by ``panto run`` (:mod:`panto_sim.hil.orchestrate`, processes) and by
``launch/hil.launch.py`` (launch_ros ``Node`` actions).  ROS-free.

Controllers come from the entry-point group :data:`CONTROLLER_GROUP`, the one registry of
controllers: a package registers one :class:`ControllerSpec` per controller, giving its node
(if it has one) and its offline closed-loop adapter (if it has one), so this package names
none of them. Built in for runs: ``none`` (no controller) and ``external`` (the user's
controller, started by the user).
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field
from typing import Callable

from panto_sim.catenary.runs import elastic_grid, load_description, parse_catenary
from panto_sim.model.params import load_parameters

CONTROLLER_GROUP = 'panto.controllers'
BUILTIN_CONTROLLERS = ('none', 'external')
MODES = ('lockstep', 'realtime')
#: Steps the clock-driven peers (catenary, feedforward) publish ahead of the clock.
LOOKAHEAD = {'lockstep': 10, 'realtime': 50}
#: Peers' wait for the run at start [s]: an external controller is started by hand.
STARTUP_TIMEOUT = {'external': 300.0}
DEFAULT_STARTUP_TIMEOUT = 30.0


@dataclass
class RunConfig:
    """What to run; every field maps to a ``panto run`` option (and a launch argument)."""

    mode: str = 'lockstep'
    controller: str = 'none'
    params_file: str | None = None
    dt: float | None = None
    duration: float | None = None
    feedforward_file: str | None = None
    record_dir: str | None = None
    record_name: str | None = None
    overwrite: bool = False                  # replace an existing recording of that name
    real_time_factor: float = 1.0
    realtime_priority: int = 0
    timeout_policy: str = 'hold'
    command_timeout: float = 1.0
    startup_timeout: float | None = None
    u_max: float | None = None
    domain_id: int | None = None
    network: bool = False
    log_dir: str | None = None
    model_params_file: str | None = None     # the model-based controllers' own model
    catenary: str = 'eq1'                    # eq1, elastic or elastic:FILE
    contact_law: str = 'bilateral'           # on the elastic line
    controller_parameters: dict = field(default_factory=dict)
    simulator_parameters: dict = field(default_factory=dict)
    #: the live view (node ``live``): its settings (panto_sim.live.settings) by name, e.g.
    #: {'rerun_port': 9876}; empty: no live view
    live: dict = field(default_factory=dict)

    def startup(self) -> float:
        """The simulator's wait for its peers [s] (beyond the live view's wait for a client)."""
        wait = float(self.live.get('wait_for_client', 0.0))
        if self.startup_timeout is not None:
            return self.startup_timeout + wait
        return STARTUP_TIMEOUT.get(self.controller, DEFAULT_STARTUP_TIMEOUT) + wait


@dataclass(frozen=True)
class ControllerSpec:
    """A controller node that ``panto run --controller NAME`` and the launch file start.

    ``parameters(cfg)``: its ROS parameters for the run; ``attachment(cfg)``: a file the
    recording carries (e.g. the feedforward file), or None; ``check(cfg, params)``: raises
    ValueError (one line) if the run cannot work with it, before any process starts.
    ``clock_driven``: it follows ``/clock`` (gets ``use_sim_time`` and ``lookahead``).
    ``preview(cfg)``: the support preview it uses [s] (a predictive controller: its horizon);
    the catenary then publishes that far ahead (the known line geometry ahead of a train).
    ``realtime_priority``: the node takes the ``realtime_priority`` setting
    (:data:`panto_sim.hil.settings.PEER_PRIORITY`), so a realtime run can give it one.
    ``publishes_ahead``: none of its commands answers the plant, all go out ``lookahead``
    steps ahead of the clock (a file played back); it takes the ``nice`` and
    ``middleware_priority`` settings (:data:`~panto_sim.hil.settings.PEER_NICE`,
    :data:`~panto_sim.hil.settings.PEER_MIDDLEWARE`) and :func:`peer_scheduling` may give it
    those instead of SCHED_FIFO for every thread.
    No ``executable``: a controller of the offline closed loop only. ``loop``: its adapter
    to the offline closed loop (a type of the control package, opaque here), or None.
    """

    name: str
    package: str = ''
    executable: str = ''
    clock_driven: bool = False
    parameters: Callable = lambda cfg: {}
    attachment: Callable = lambda cfg: None
    check: Callable = lambda cfg, params: None
    preview: Callable = lambda cfg: 0.0
    realtime_priority: bool = False
    publishes_ahead: bool = False
    loop: object = None


@dataclass
class NodeSpec:
    """One node of the run: ``ros2 run <package> <executable>`` with these parameters."""

    name: str
    package: str
    executable: str
    parameters: dict
    model_parameters: bool = True        # gets the model parameter file and dt/duration
    announce: str = ''                   # log lines with this marker are shown to the user


#: The catenary's largest lookahead [steps] (its parameter range).
MAX_LOOKAHEAD = 1000


def lookahead(cfg: RunConfig, spec: ControllerSpec | None) -> int:
    """Steps the clock-driven peers publish ahead: the mode's, or a controller's preview."""
    steps = LOOKAHEAD[cfg.mode]
    preview = spec.preview(cfg) if spec is not None else 0.0
    if preview > 0:
        dt = cfg.dt or load_parameters(cfg.params_file).dt
        steps = max(steps, min(MAX_LOOKAHEAD, math.ceil(preview / dt - 1e-9) + 1))
    return steps


def controllers() -> dict:
    """{name: ControllerSpec} of the installed packages (entry-point group)."""
    from importlib.metadata import entry_points

    specs = {}
    for entry in entry_points(group=CONTROLLER_GROUP):
        spec = entry.load()
        specs[spec.name] = spec
    return specs


#: ``controller_names`` kinds: controllers with a node (``panto run``, the launch file) and
#: controllers of the offline closed loop (``panto sweep``, ``panto robustness``).
NODE, LOOP = 'node', 'loop'


def controller_names(kind: str = NODE) -> tuple:
    """The registered controllers of one kind: ``NODE``: ``none``, every controller with a
    node, ``external``; ``LOOP``: every controller with an offline closed-loop adapter."""
    specs = controllers()
    if kind == LOOP:
        return tuple(sorted(name for name, spec in specs.items() if spec.loop is not None))
    nodes = sorted(name for name, spec in specs.items()
                   if spec.executable and name not in BUILTIN_CONTROLLERS)
    return BUILTIN_CONTROLLERS[:1] + tuple(nodes) + BUILTIN_CONTROLLERS[1:]


def controller_spec(name: str) -> ControllerSpec | None:
    """The spec of a controller with a node; None for the built-in ones; ValueError if there
    is no such node."""
    if name in BUILTIN_CONTROLLERS:
        return None
    spec = controllers().get(name)
    if spec is None or not spec.executable:
        raise ValueError(f'controller {name!r} is not installed: one of '
                         f'{", ".join(controller_names())}')
    return spec


#: Longest recording name [bytes, UTF-8]: with '.mcap' and the lock file's '.' and '.lock'
#: it stays below the file-name limit of Linux file systems (255 bytes).
MAX_NAME_BYTES = 200
RECORDING_SUFFIX = '.mcap'


def recording_name(name: str | None, cfg: RunConfig | None = None) -> str:
    """The checked recording name (``--name``): one path component of at most
    :data:`MAX_NAME_BYTES` bytes, without the ``.mcap`` suffix (given or not); None or ''
    gives ``run_<mode>_<controller>_<date>_<time>``. ValueError (one line) if unusable."""
    if not name:
        cfg = cfg or RunConfig()
        return time.strftime(f'run_{cfg.mode}_{cfg.controller}_%Y%m%d_%H%M%S')
    shown = name if len(name) <= 60 else name[:57] + '...'
    if name.lower().endswith(RECORDING_SUFFIX):
        name = name[:-len(RECORDING_SUFFIX)]
    if '/' in name or '\0' in name or name in ('', '.', '..'):
        raise ValueError(f'recording name {shown!r}: must be a file name (one path component '
                         f'without "/"), not a path; the folder is --record')
    if any(ord(c) < 32 for c in name):
        raise ValueError(f'recording name {shown!r}: contains a control character')
    try:
        size = len(name.encode('utf-8'))
    except UnicodeEncodeError:
        raise ValueError(f'recording name {shown!r}: not valid text') from None
    if size > MAX_NAME_BYTES:
        raise ValueError(f'recording name of {size} bytes: at most {MAX_NAME_BYTES} bytes '
                         f'(the file system limits a file name to 255)')
    return name


def recording_path(cfg: RunConfig) -> str | None:
    """Absolute path of the run's MCAP file, or None without recording."""
    if not cfg.record_dir:
        return None
    name = recording_name(cfg.record_name, cfg)
    return os.path.abspath(os.path.join(cfg.record_dir, name + RECORDING_SUFFIX))


def peer_priority(cfg: RunConfig) -> int:
    """SCHED_FIFO priority of the nodes that feed the plant: just below the simulator's.

    A starved catenary or controller stalls a prioritized simulator (its inputs arrive in
    bursts; docs/benchmarks.md), so a realtime run with
    a priority gives them one too; 0 (normal scheduling) otherwise.
    """
    if cfg.mode != 'realtime' or cfg.realtime_priority <= 0:
        return 0
    return max(1, int(cfg.realtime_priority) - 1)


#: The nice value of a node that publishes ahead where SCHED_FIFO is kept for the step's loop.
AHEAD_NICE = -10


def peer_scheduling(cfg: RunConfig, spec: ControllerSpec | None = None) -> dict:
    """The scheduling parameters of a node that feeds the plant: {'realtime_priority':
    :func:`peer_priority`}, or {} without one.

    SCHED_FIFO is a budget (:mod:`panto_sim.hil.realtime`: a core filled by realtime threads
    stops them for ~50 ms). On the elastic line the catenary is in the step's loop and, with
    the simulator, takes over a core of realtime time at 1 kHz; there a controller that
    ``publishes_ahead`` (50 steps in a realtime run, more than such a stop) gets
    {'nice': AHEAD_NICE, 'middleware_priority': :func:`peer_priority`} instead: its own
    thread a larger share of a busy core than CPU-bound neighbours, outside the budget; its
    DDS threads, which hold the locks the realtime writers to it take, SCHED_FIFO.
    """
    priority = peer_priority(cfg)
    if not priority:
        return {}
    if spec is not None and spec.publishes_ahead and cfg.catenary != 'eq1':
        return {'nice': AHEAD_NICE, 'middleware_priority': priority}
    return {'realtime_priority': priority}


#: Marker of the live-view node's lines that ``panto run`` shows (addresses, final count).
LIVE_ANNOUNCE = 'live view: '


def node_graph(cfg: RunConfig) -> list:
    """The nodes of a run in start order: recorder, live view, catenary, controller,
    simulator."""
    if cfg.mode not in MODES:
        raise ValueError(f'mode must be one of {", ".join(MODES)}')
    spec = controller_spec(cfg.controller)
    peers = {'use_sim_time': True, 'lookahead': lookahead(cfg, spec)}
    priority = peer_scheduling(cfg)          # the catenary's
    nodes = []
    recording = recording_path(cfg)
    if recording:
        attachment = spec.attachment(cfg) if spec is not None else None
        recorder = {'output': recording, 'controller': cfg.controller,
                    'overwrite': bool(cfg.overwrite)}
        if attachment:
            recorder['feedforward_file'] = attachment
        nodes.append(NodeSpec('recorder', 'panto_sim', 'recorder', recorder,
                              model_parameters=False))
    if cfg.live:     # a best-effort subscriber: the plant waits for it at start, never after
        nodes.append(NodeSpec('live', 'panto_sim', 'live', dict(cfg.live),
                              model_parameters=False, announce=LIVE_ANNOUNCE))
    line = {'catenary': cfg.catenary} if cfg.catenary != 'eq1' else {}
    # the elastic line follows /contact_force, not the clock (no wake-up per tick)
    nodes.append(NodeSpec('catenary', 'panto_sim', 'catenary',
                          dict(peers, **priority, **line,
                               **({'use_sim_time': False} if line else {}))))
    if spec is not None:
        parameters = dict(peers) if spec.clock_driven else {'use_sim_time': True}
        if spec.realtime_priority:
            parameters.update(peer_scheduling(cfg, spec))
        parameters.update(spec.parameters(cfg))
        parameters.update(cfg.controller_parameters)
        nodes.append(NodeSpec(spec.name, spec.package, spec.executable, parameters))
    simulator = {
        'mode': cfg.mode, 'real_time_factor': float(cfg.real_time_factor),
        'realtime_priority': int(cfg.realtime_priority), 'timeout_policy': cfg.timeout_policy,
        'command_timeout': float(cfg.command_timeout), 'startup_timeout': cfg.startup(),
        'expect_command': cfg.controller != 'none',
        'command_publishers': 0 if cfg.controller == 'none' else 1,
        'wait_for_subscribers': (1 if recording else 0) + (1 if cfg.live else 0)}
    if line:
        simulator.update(line, contact_law=cfg.contact_law)
    if cfg.u_max is not None:
        simulator['u_max'] = float(cfg.u_max)
    simulator.update(cfg.simulator_parameters)
    nodes.append(NodeSpec('simulator', 'panto_sim', 'simulator', simulator))
    return nodes


def grid_parameters(cfg: RunConfig) -> dict:
    """dt and duration given for the run (the parameter file's otherwise); on the elastic
    line both, by its rule (:func:`panto_sim.catenary.runs.elastic_grid`)."""
    dt, duration = cfg.dt, cfg.duration
    if cfg.catenary != 'eq1':
        dt, duration = elastic_grid(load_description(parse_catenary(cfg.catenary)), dt,
                                    duration)
    return {key: float(value) for key, value in (('dt', dt), ('duration', duration))
            if value is not None}
