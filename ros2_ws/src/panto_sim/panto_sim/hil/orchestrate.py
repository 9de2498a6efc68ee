"""Start the node set as separate processes (the executables ``ros2 run`` uses), wait for the
run to finish and shut everything down cleanly. ROS-free: it only spawns processes.

Used by ``scripts/panto run`` and ``scripts/panto study``; ``launch/hil.launch.py`` is the
equivalent for a standard ROS 2 install.
"""

from __future__ import annotations

import fcntl
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field

CONTROLLERS = ('none', 'feedforward', 'pid', 'external')
#: Steps the catenary and the feedforward publish ahead of the clock in realtime runs.
REALTIME_LOOKAHEAD = 50
#: Grace periods of the shutdown sequence SIGINT -> SIGTERM -> SIGKILL [s].
SHUTDOWN_GRACE = (5.0, 3.0)


class OrchestrationError(RuntimeError):
    """A node failed; the message names it and quotes its error line."""


def executable(package: str, name: str) -> str:
    """Path of an installed node executable: <prefix>/lib/<package>/<name>."""
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix
    try:
        prefix = get_package_prefix(package)
    except PackageNotFoundError:
        raise OrchestrationError(f'package {package!r} is not installed: run '
                                 f'./scripts/setup_env (or colcon build) first') from None
    path = os.path.join(prefix, 'lib', package, name)
    if not os.access(path, os.X_OK):
        raise OrchestrationError(f'executable {path} not found: rebuild the workspace')
    return path


def ros_float(value: float) -> str:
    """A command-line parameter value that ROS parses as a double (5 -> '5.0')."""
    text = repr(float(value))
    return text if any(c in text for c in '.einf') else text + '.0'


#: Domains 1-101: their DDS ports stay below Linux's ephemeral port range (32768-60999).
DOMAIN_RANGE = range(1, 102)
DOMAIN_LOCK_DIR = os.path.join(tempfile.gettempdir(), 'panto-domains')


def allocate_domain():
    """(domain id, lock file) of a free domain: one that no other panto run holds.

    The lock (flock on /tmp/panto-domains/<id>.lock) is kept by the returned open file until
    it is closed, i.e. for the whole run, so runs started at once never share a domain.
    """
    os.makedirs(DOMAIN_LOCK_DIR, exist_ok=True)
    for domain in random.sample(DOMAIN_RANGE, len(DOMAIN_RANGE)):
        handle = open(os.path.join(DOMAIN_LOCK_DIR, f'{domain}.lock'), 'w')
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return domain, handle
        except OSError:
            handle.close()
    raise OrchestrationError('no free ROS domain in 1-101 (all held by other panto runs)')


def ros_environment(domain_id: int | None = None, network: bool = False) -> tuple:
    """Environment for the nodes: an isolated domain and localhost-only discovery.

    ``domain_id`` None: $ROS_DOMAIN_ID if set, else a free one from :func:`allocate_domain`
    (returned with its lock file, to keep open for the run). ``network``
    True keeps discovery on every interface (a real rig on a LAN).
    """
    env = dict(os.environ)
    lock = None
    if domain_id is None:
        if env.get('ROS_DOMAIN_ID'):
            domain_id = int(env['ROS_DOMAIN_ID'])
        else:
            domain_id, lock = allocate_domain()
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'SUBNET' if network else 'LOCALHOST'
    env.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    env['PYTHONUNBUFFERED'] = '1'
    return env, lock


@dataclass
class RunConfig:
    """What to run; every field maps to a ``panto run`` option."""

    mode: str = 'lockstep'
    controller: str = 'none'
    params_file: str | None = None
    dt: float | None = None
    duration: float | None = None
    feedforward_file: str | None = None
    record_dir: str | None = None
    record_name: str | None = None
    real_time_factor: float = 1.0
    realtime_priority: int = 0
    timeout_policy: str = 'hold'
    command_timeout: float = 1.0
    startup_timeout: float = 30.0
    domain_id: int | None = None
    network: bool = False
    log_dir: str | None = None
    pid_gains: dict = field(default_factory=dict)
    extra_simulator_args: list = field(default_factory=list)


@dataclass
class NodeProcess:
    name: str
    cmd: list
    log_path: str
    proc: subprocess.Popen | None = None

    def started(self) -> bool:
        """Whether the simulator's log says the first step ran."""
        try:
            with open(self.log_path, encoding='utf-8', errors='replace') as stream:
                return 'running: first step' in stream.read()
        except OSError:
            return False

    def error_line(self) -> str:
        """The last error line of the node's log (or its last line)."""
        try:
            with open(self.log_path, encoding='utf-8', errors='replace') as stream:
                lines = [line.strip() for line in stream if line.strip()]
        except OSError:
            return ''
        errors = [line for line in lines if 'error' in line.lower()]
        return (errors or lines or [''])[-1]


@dataclass
class RunResult:
    returncode: int
    recording: str | None
    log_dir: str
    codes: dict
    domain_id: int
    wall_time: float
    lost_nodes: list = field(default_factory=list)


def feedforward_path(cfg: RunConfig) -> str:
    """The feedforward file of a run: the given one or the shipped reference."""
    if cfg.feedforward_file:
        return os.path.abspath(cfg.feedforward_file)
    from panto_sim.formats.feedforward import reference_feedforward_file
    return reference_feedforward_file()


def _common_args(cfg: RunConfig, params_file: str) -> list:
    args = ['--ros-args', '--params-file', params_file]
    if cfg.dt is not None:
        args += ['-p', f'dt:={ros_float(cfg.dt)}']
    if cfg.duration is not None:
        args += ['-p', f'duration:={ros_float(cfg.duration)}']
    return args


def build_commands(cfg: RunConfig, log_dir: str) -> list:
    """The node processes of a run, in start order (recorder, catenary, controller, sim)."""
    from panto_sim.model.params import default_parameter_file
    params_file = os.path.abspath(cfg.params_file or default_parameter_file())
    common = _common_args(cfg, params_file)
    # realtime: peers publish inputs 50 steps ahead so their scheduling jitter is absorbed
    sim_time = ['-p', 'use_sim_time:=true', '-p',
                f'lookahead:={REALTIME_LOOKAHEAD if cfg.mode == "realtime" else 10}']
    nodes = []
    recording = None
    if cfg.record_dir:
        name = cfg.record_name or time.strftime(f'run_{cfg.mode}_{cfg.controller}_%Y%m%d_%H%M%S')
        recording = os.path.abspath(os.path.join(cfg.record_dir, name + '.mcap'))
        rec = [executable('panto_sim', 'recorder'), '--ros-args', '-p',
               f'output:={recording}', '-p', f'controller:={cfg.controller}']
        if cfg.controller == 'feedforward':
            rec += ['-p', f'feedforward_file:={feedforward_path(cfg)}']
        nodes.append(NodeProcess('recorder', rec, os.path.join(log_dir, 'recorder.log')))
    nodes.append(NodeProcess('catenary', [executable('panto_sim', 'catenary')] + common
                             + sim_time, os.path.join(log_dir, 'catenary.log')))
    if cfg.controller == 'feedforward':
        cmd = [executable('panto_control', 'feedforward')] + common + sim_time + [
            '-p', f'feedforward_file:={feedforward_path(cfg)}']
        nodes.append(NodeProcess('feedforward', cmd, os.path.join(log_dir, 'controller.log')))
    elif cfg.controller == 'pid':
        cmd = [executable('panto_control', 'contact_force_pid')] + common + [
            '-p', 'use_sim_time:=true']
        for key, value in cfg.pid_gains.items():
            cmd += ['-p', f'{key}:={ros_float(value)}']
        nodes.append(NodeProcess('contact_force_pid', cmd,
                                 os.path.join(log_dir, 'controller.log')))
    sim = [executable('panto_sim', 'simulator')] + common + [
        '-p', f'mode:={cfg.mode}',
        '-p', f'real_time_factor:={ros_float(cfg.real_time_factor)}',
        '-p', f'realtime_priority:={cfg.realtime_priority}',
        '-p', f'timeout_policy:={cfg.timeout_policy}',
        '-p', f'command_timeout:={ros_float(cfg.command_timeout)}',
        '-p', f'startup_timeout:={ros_float(cfg.startup_timeout)}',
        '-p', f'expect_command:={"true" if cfg.controller != "none" else "false"}',
        '-p', f'wait_for_subscribers:={1 if cfg.record_dir else 0}']
    sim += list(cfg.extra_simulator_args)
    nodes.append(NodeProcess('simulator', sim, os.path.join(log_dir, 'simulator.log')))
    return nodes, recording


def _recorder_failed(node: NodeProcess, cfg: RunConfig, echo):
    """A recorder that exits non-zero fails the run: lockstep stops at once (returns the
    node as the failure); realtime is told at once and fails at the end (returns None)."""
    if cfg.mode == 'lockstep':
        return node
    echo(f'panto run: warning: the recording stopped, the run goes on unrecorded: '
         f'{node.error_line()}')
    return None


def stop_process(proc: subprocess.Popen, grace=SHUTDOWN_GRACE) -> int:
    """SIGINT, then SIGTERM, then SIGKILL the process group; returns the exit code."""
    for sig, wait in ((signal.SIGINT, grace[0]), (signal.SIGTERM, grace[1]),
                      (signal.SIGKILL, 5.0)):
        if proc.poll() is not None:
            break
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            break
        try:
            proc.wait(timeout=wait)
        except subprocess.TimeoutExpired:
            continue
    return proc.wait()


def run(cfg: RunConfig, echo=print) -> RunResult:
    """Run the node set; raises OrchestrationError when a node fails (after cleanup)."""
    if cfg.controller not in CONTROLLERS:
        raise OrchestrationError(f'controller must be one of {", ".join(CONTROLLERS)}')
    log_dir = cfg.log_dir or (cfg.record_dir and os.path.join(cfg.record_dir, 'logs')) or \
        os.path.join(os.getcwd(), 'runs', 'logs')
    os.makedirs(log_dir, exist_ok=True)
    if cfg.record_dir:
        os.makedirs(cfg.record_dir, exist_ok=True)
    env, domain_lock = ros_environment(cfg.domain_id, cfg.network)
    nodes, recording = build_commands(cfg, log_dir)
    start = time.perf_counter()
    codes = {}
    failure = None
    running = False
    lost = []
    try:
        for node in nodes:
            log = open(node.log_path, 'w', encoding='utf-8')
            node.proc = subprocess.Popen(node.cmd, stdout=log, stderr=subprocess.STDOUT,
                                         env=env, start_new_session=True)
            log.close()
        if cfg.controller == 'external':
            echo(f'waiting for an external controller on ROS_DOMAIN_ID={env["ROS_DOMAIN_ID"]}'
                 f' (ROS_AUTOMATIC_DISCOVERY_RANGE={env["ROS_AUTOMATIC_DISCOVERY_RANGE"]}): '
                 f'subscribe /contact_force, publish /pantograph/command')
        simulator = nodes[-1]
        while simulator.proc.poll() is None:
            running = running or simulator.started()
            for node in nodes[:-1]:
                code = node.proc.poll()
                if code is not None and node.name not in codes:
                    codes[node.name] = code
                    if node.name == 'recorder' and code != 0:    # cannot record (disk full)
                        failure = _recorder_failed(node, cfg, echo) or failure
                    elif running:    # the simulator's timeout policy handles a lost peer
                        lost.append(node.name)
                        echo(f'panto run: warning: node {node.name} exited with code {code} '
                             f'during the run; the simulator applies its timeout policy')
                    elif code != 0 and failure is None:
                        failure = node          # a peer that cannot start: stop at once
            if failure is not None:
                break
            time.sleep(0.05)
    except KeyboardInterrupt:
        echo('interrupted: stopping the nodes')
        failure = failure or nodes[-1]
    finally:
        # simulator first (so the recorder still gets its last messages), then the rest
        for node in reversed(nodes):
            if node.proc is not None:
                codes[node.name] = stop_process(node.proc) if node.name not in codes or \
                    node.proc.poll() is None else node.proc.returncode
    wall = time.perf_counter() - start
    if domain_lock is not None:
        domain_lock.close()
    bad = {name: code for name, code in codes.items()
           if code not in (0, -signal.SIGINT, 130) and name not in lost}
    if failure is not None or bad:
        culprit = failure or next(n for n in nodes if n.name in bad)
        raise OrchestrationError(
            f'node {culprit.name} failed (exit code {codes.get(culprit.name)}): '
            f'{culprit.error_line()} [logs: {log_dir}]')
    return RunResult(0, recording, log_dir, codes, int(env['ROS_DOMAIN_ID']), wall, lost)


def main_error(message: str) -> int:
    print(f'panto run: error: {message}', file=sys.stderr)
    return 1
