"""Run integrity of `panto run` and the node graph: domains are locked whatever chose them,
no node outlives its run, interruptions and cross-talk are reported, peers follow the
simulator's grid, and `panto run` and the launch file start the same graph."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from hil_helpers import TOPICS, Listener, finish, node_cmd, start_run

from panto_msgs.msg import ActuatorCommand
from panto_sim.hil.graph import RunConfig, node_graph
from panto_sim.hil.orchestrate import HELD_DOMAIN_VARIABLE, allocate_domain, lock_domain
from panto_sim.model.integrator import simulate
from panto_sim.model.params import load_parameters

PANTO = [sys.executable, '-m', 'panto_sim.cli.main']


def run_env(**extra):
    env = {k: v for k, v in os.environ.items()
           if k not in ('ROS_DOMAIN_ID', HELD_DOMAIN_VARIABLE)}
    env.update(extra)
    return env


def children_of(pid):
    out = subprocess.run(['pgrep', '-P', str(pid)], capture_output=True, text=True).stdout
    return [int(p) for p in out.split()]


def alive(pid):
    try:
        with open(f'/proc/{pid}/stat') as stream:
            return stream.read().split()[2] != 'Z'
    except OSError:
        return False


def holders(domain):
    """The processes that have the domain's lock file open (for a failure message)."""
    found = []
    for pid in filter(str.isdigit, os.listdir('/proc')):
        try:
            fds = os.listdir(f'/proc/{pid}/fd')
            if any(os.readlink(f'/proc/{pid}/fd/{fd}').endswith(f'/{domain}.lock')
                   for fd in fds):
                found.append(open(f'/proc/{pid}/cmdline').read().replace('\0', ' ')[:200])
        except OSError:
            continue
    return found


def wait_for_first_step(log, timeout=90):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if log.exists() and 'first step' in log.read_text():
            return True
        time.sleep(0.1)
    return False


# ------------------------------------------------------------------------------ the graph
def test_the_graph_gives_the_recorder_the_feedforward_file_and_orders_the_nodes():
    cfg = RunConfig(controller='feedforward', record_dir='/tmp/x', record_name='r')
    nodes = node_graph(cfg)
    assert [n.name for n in nodes] == ['recorder', 'catenary', 'feedforward', 'simulator']
    recorder, _, controller, simulator = nodes
    assert recorder.parameters['feedforward_file'] == controller.parameters['feedforward_file']
    assert os.path.isfile(recorder.parameters['feedforward_file'])
    assert simulator.parameters['expect_command'] and \
        simulator.parameters['command_publishers'] == 1
    none = node_graph(RunConfig())
    assert [n.name for n in none] == ['catenary', 'simulator']
    assert none[-1].parameters['command_publishers'] == 0


def test_a_prioritized_realtime_run_gives_the_nodes_that_feed_the_plant_a_lower_priority():
    from panto_sim.hil.graph import controllers

    for name in ('feedforward', 'pid', 'mpc'):
        nodes = {n.name: n.parameters for n in node_graph(RunConfig(
            mode='realtime', controller=name, realtime_priority=50, dt=0.001,
            record_dir='/tmp/x'))}
        assert nodes['simulator']['realtime_priority'] == 50
        assert nodes['catenary']['realtime_priority'] == 49
        assert nodes[controllers()[name].name]['realtime_priority'] == 49
        assert 'realtime_priority' not in nodes['recorder']
    for cfg in (RunConfig(mode='realtime', controller='pid'),            # no priority asked
                RunConfig(mode='lockstep', controller='pid', realtime_priority=50)):
        assert all('realtime_priority' not in n.parameters for n in node_graph(cfg)
                   if n.name != 'simulator')
    low = node_graph(RunConfig(mode='realtime', realtime_priority=1))
    assert low[0].parameters['realtime_priority'] == 1                  # FIFO's lowest


def test_on_the_elastic_line_a_feedforward_runs_at_a_nice_value_not_sched_fifo():
    """The elastic catenary is in the step's loop: SCHED_FIFO goes to it, the simulator and
    a controller that answers the plant; the feedforward (50 steps ahead) gets nice -10 for
    its own thread and SCHED_FIFO P - 1 for its middleware's threads only."""
    from panto_sim.hil.graph import AHEAD_NICE

    for name, expected in (('feedforward', {'nice': AHEAD_NICE, 'middleware_priority': 49}),
                           ('pid', {'realtime_priority': 49}),
                           ('mpc', {'realtime_priority': 49})):
        nodes = {n.name: n.parameters for n in node_graph(RunConfig(
            mode='realtime', controller=name, realtime_priority=50, dt=0.001,
            catenary='elastic'))}
        assert nodes['catenary']['realtime_priority'] == 49
        controller = nodes[name]
        assert {key: controller[key] for key in ('nice', 'realtime_priority',
                                                 'middleware_priority')
                if key in controller} == expected, (name, controller)
    lockstep = node_graph(RunConfig(mode='lockstep', controller='feedforward',
                                    realtime_priority=50, catenary='elastic'))
    assert all('nice' not in n.parameters and 'middleware_priority' not in n.parameters
               for n in lockstep)


def test_a_domain_held_by_another_run_is_refused_with_one_line(tmp_path):
    domain, lock = allocate_domain()
    try:
        for env, args in ((run_env(), ['--domain-id', str(domain)]),
                          (run_env(ROS_DOMAIN_ID=str(domain)), [])):
            result = subprocess.run(PANTO + ['run', '--duration', '0.1'] + args, env=env,
                                    capture_output=True, text=True, timeout=120)
            assert result.returncode == 2, result.stdout + result.stderr
            lines = result.stderr.strip().splitlines()
            assert len(lines) == 1 and 'in use by another panto run' in lines[0]
            assert f'domain {domain}' in lines[0]
    finally:
        lock.close()


# ------------------------------------------------------------------------------ processes
@pytest.mark.usefixtures('ros_env')   # starts ROS processes: the ros set
def test_sigkill_of_panto_run_takes_its_nodes_along_and_keeps_the_lock_until_then(tmp_path):
    domain, lock = allocate_domain()
    lock.close()
    proc = subprocess.Popen(PANTO + ['run', '--dt', '0.001', '--duration', '60', '--record',
                                     str(tmp_path), '--name', 'killed', '--domain-id',
                                     str(domain)], env=run_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    assert wait_for_first_step(tmp_path / 'logs' / 'killed' / 'simulator.log'), proc.stdout
    children = children_of(proc.pid)
    assert len(children) == 3                       # recorder, catenary, simulator
    proc.kill()
    proc.wait()
    held_while_alive = lock_domain(domain)          # the children still hold it
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and any(alive(p) for p in children):
        time.sleep(0.1)
    assert not any(alive(p) for p in children), 'a node outlived its run'
    assert held_while_alive is None
    deadline = time.monotonic() + 5
    free = lock_domain(domain)
    while free is None and time.monotonic() < deadline:
        time.sleep(0.1)
        free = lock_domain(domain)
    assert free is not None, holders(domain)        # released with the last node
    free.close()
    from panto_sim.recording.reader import open_run
    run = open_run(str(tmp_path / 'killed.mcap'))   # the recorder finalized its file
    steps = [m.step for m in run.decoded('/contact_force')]
    assert steps and steps == list(range(len(steps)))


@pytest.mark.usefixtures('ros_env')   # starts ROS processes: the ros set
def test_ctrl_c_ends_panto_run_with_130_naming_the_step(tmp_path):
    proc = subprocess.Popen(PANTO + ['run', '--dt', '0.001', '--duration', '60', '--record',
                                     str(tmp_path), '--name', 'cut'], env=run_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert wait_for_first_step(tmp_path / 'logs' / 'cut' / 'simulator.log')
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, out + err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and 'interrupted by SIGINT' in lines[0] and 'at step' in lines[0]
    step = int(lines[0].split('at step ')[1].split()[0])
    from panto_sim.recording.reader import open_run
    run = open_run(str(tmp_path / 'cut.mcap'))
    assert run.counts['/contact_force'] == step


def test_a_command_from_outside_a_run_without_controller_stops_it(spawn, tmp_path):
    """Cross-talk: another run's controller (here: a test publisher) on the same domain."""
    params = load_parameters().replace(dt=0.001, duration=30.0)
    intruder = Listener({}, publishers={'/pantograph/command': ActuatorCommand},
                        name='intruder')
    try:
        simulator, _, logs = start_run(spawn, tmp_path, params.dt, params.duration,
                                       command_publishers=0, wait_for_subscribers=0)
        assert wait_for_first_step(tmp_path / 'simulator.log')
        msg = ActuatorCommand(force=5.0)
        deadline = time.monotonic() + 20
        while simulator.poll() is None and time.monotonic() < deadline:
            msg.header.stamp.sec = int(time.monotonic()) % 20 + 1      # a step ahead
            intruder.publishers['/pantograph/command'].publish(msg)
            time.sleep(0.05)
        code = simulator.wait(timeout=30)
    finally:
        intruder.close()
    logs['simulator'].seek(0)
    text = logs['simulator'].read()
    assert code == 1 and 'cross-talk' in text, text


def test_the_catenary_follows_the_simulator_grid(spawn, tmp_path):
    """The catenary is given the reference 10 s; the simulator runs 16 s: no support miss."""
    params = load_parameters().replace(duration=16.0)
    listener = Listener(TOPICS)
    try:
        logs = {}

        def launch(name, cmd):
            logs[name] = open(tmp_path / f'{name}.log', 'w+', encoding='utf-8')
            return spawn(cmd, stdout=logs[name], stderr=logs[name])
        launch('catenary', node_cmd('panto_sim', 'catenary', use_sim_time=True))
        simulator = launch('simulator', node_cmd('panto_sim', 'simulator', duration=16.0,
                                                 wait_for_subscribers=1))
        text = finish(simulator, logs)
        assert listener.wait_for(
            lambda: len(listener.messages['/contact_force']) >= params.steps + 1)
    finally:
        listener.close()
    assert 'support missed 0 ' in text, text
    forces = sorted(listener.messages['/contact_force'], key=lambda m: m.step)
    assert np.array_equal([m.force for m in forces], simulate(params).contact_force)
    logs['catenary'].seek(0)
    assert 'following the simulator' in logs['catenary'].read()


def test_launch_returns_non_zero_when_a_node_fails(ros_env):
    """`ros2 launch panto_sim hil.launch.py controller:=feedforward duration:=20.0`: the
    feedforward file covers 10 s, its node exits 2, the launch returns 1.
    Driven through launch.LaunchService; needs launch_ros, which requirements/lock.txt does
    not hold: skipped unless launch_ros is importable (docs/hil.md)."""
    pytest.importorskip('launch_ros')
    code = ('import sys\nfrom launch import LaunchService\n'
            'from launch.actions import IncludeLaunchDescription\n'
            'from launch.launch_description_sources import PythonLaunchDescriptionSource\n'
            'from ament_index_python.packages import get_package_share_directory as share\n'
            'ls = LaunchService()\n'
            'ls.include_launch_description(IncludeLaunchDescription('
            'PythonLaunchDescriptionSource(share("panto_sim") + "/launch/hil.launch.py"), '
            'launch_arguments={"controller": "feedforward", "duration": "20.0"}.items()))\n'
            'sys.exit(ls.run())\n')
    result = subprocess.run([sys.executable, '-c', code], env=ros_env, capture_output=True,
                            text=True, timeout=120)
    assert result.returncode == 1, result.stdout + result.stderr
    assert 'node feedforward exited with code 2' in result.stdout + result.stderr


@pytest.mark.usefixtures('ros_env')   # starts ROS processes: the ros set
def test_a_recorded_run_describes_itself_in_one_metadata_record(tmp_path):
    """The graph gives the recorder the controller's file: the recording holds one
    `panto_run` record with the feedforward's SHA-256 and the file as an attachment (the
    same graph starts `ros2 launch panto_sim hil.launch.py`)."""
    import hashlib

    from mcap.reader import make_reader

    from panto_control.ocp.files import reference_feedforward_file

    result = subprocess.run(PANTO + ['run', '--controller', 'feedforward', '--duration', '1.0',
                                     '--record', str(tmp_path), '--name', 'ff'],
                            env=run_env(), capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    with open(tmp_path / 'ff.mcap', 'rb') as stream:
        reader = make_reader(stream)
        records = [m for m in reader.iter_metadata() if m.name == 'panto_run']
        attachments = {a.name: bytes(a.data) for a in reader.iter_attachments()}
    assert len(records) == 1
    shipped = open(reference_feedforward_file(), 'rb').read()
    assert records[0].metadata['feedforward_sha256'] == hashlib.sha256(shipped).hexdigest()
    assert attachments[os.path.basename(reference_feedforward_file())] == shipped
    assert 'commands used 50 missed 0' in result.stdout


def test_the_mpc_gets_its_model_file_and_the_catenary_previews_its_horizon():
    from panto_control.mpc.config import load_config

    config = load_config()
    cfg = RunConfig(controller='mpc', dt=0.001, model_params_file='model.yaml')
    catenary, mpc, simulator = node_graph(cfg)
    horizon_steps = round(config.length / cfg.dt)
    assert catenary.parameters['lookahead'] == mpc.parameters['lookahead'] > horizon_steps
    assert mpc.parameters['model_params'] == os.path.abspath('model.yaml')
    assert 'model_params' not in simulator.parameters        # the plant keeps its own file


#: Prints the thread count of every OpenBLAS library loaded after importing the modules given.
BLAS_THREADS = r'''
import ctypes, importlib, sys
for module in sys.argv[1:]:
    importlib.import_module(module)
import numpy, scipy.linalg  # noqa: F401  (both bundle an OpenBLAS)
NAMES = ('scipy_openblas_get_num_threads64_', 'scipy_openblas_get_num_threads',
         'openblas_get_num_threads64_', 'openblas_get_num_threads')
libraries = sorted({line.split()[-1] for line in open('/proc/self/maps')
                    if 'openblas' in line.split()[-1]})
counts = []
for path in libraries:
    library = ctypes.CDLL(path)
    name = next(n for n in NAMES if hasattr(library, n))
    counts.append(getattr(library, name)())
print(*counts)
'''


def blas_threads(*modules):
    """The thread counts of the OpenBLAS libraries of a fresh process that imports
    ``modules`` first (OPENBLAS_NUM_THREADS not set by the environment)."""
    env = {k: v for k, v in os.environ.items() if k != 'OPENBLAS_NUM_THREADS'}
    out = subprocess.run([sys.executable, '-c', BLAS_THREADS, *modules], env=env, check=True,
                         capture_output=True, text=True, timeout=120).stdout
    return [int(n) for n in out.split()]


def test_node_processes_run_blas_on_one_thread():
    """An OpenBLAS pool thread spins ~0.1 s after a call, at the node's SCHED_FIFO priority
    in a realtime run: the node packages limit BLAS to the calling thread before numpy
    loads. Read from each OpenBLAS library the process loaded; without a node package the
    same process gets a pool on a machine with more than one core."""
    for module in ('panto_sim.nodes.catenary', 'panto_control.nodes.feedforward',
                   'panto_sim.live.subscriber'):
        counts = blas_threads(module)
        assert len(counts) >= 2 and set(counts) == {1}, (module, counts)
    if (os.cpu_count() or 1) > 1:
        assert max(blas_threads()) > 1
