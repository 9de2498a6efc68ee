"""Reliability: bad input gets one clear error, faults are survived and reported, load is held.
Multi-process tests on the run's isolated ROS domain."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from hil_helpers import TOPICS, Listener, finish, node_cmd, start_run, wait_all
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters

from panto_msgs.msg import ActuatorCommand
from panto_sim.formats.feedforward import Feedforward, FeedforwardFileError, read_feedforward
from panto_sim.model.integrator import simulate
from panto_sim.model.params import default_parameter_file, load_parameters

REFERENCE_YAML = open(default_parameter_file(), encoding='utf-8').read()

BAD_FILES = {
    'missing': (REFERENCE_YAML.replace('    m3: 15.0', ''), 'm3'),
    'unknown': (REFERENCE_YAML.replace('    m3: 15.0', '    m3: 15.0\n    m6: 1.0'), 'm6'),
    'wrong type': (REFERENCE_YAML.replace('k1: 50000.0', 'k1: stiff'), 'k1'),
    'integer': (REFERENCE_YAML.replace('k1: 50000.0', 'k1: 50000'), 'k1'),
    'nan': (REFERENCE_YAML.replace('L4: 0.90', 'L4: .nan'), 'L4'),
    'inf': (REFERENCE_YAML.replace('H1: 0.145', 'H1: .inf'), 'H1'),
    'negative mass': (REFERENCE_YAML.replace('m5: 7.5', 'm5: -7.5'), 'm5'),
    'zero length': (REFERENCE_YAML.replace('L2: 0.08', 'L2: 0.0'), 'L2'),
    'negative damping': (REFERENCE_YAML.replace('r2: 10.0', 'r2: -1.0'), 'r2'),
    'open loop': (REFERENCE_YAML.replace('theta3_0: -0.698132', 'theta3_0: -0.6'), 'loop'),
    'zero dt': (REFERENCE_YAML.replace('dt: 0.02', 'dt: 0.0'), 'dt'),
    'negative duration': (REFERENCE_YAML.replace('duration: 10.0', 'duration: -1.0'),
                          'duration'),
}


def error_lines(text):
    return [line for line in text.splitlines() if 'error' in line.lower()]


@pytest.mark.parametrize('case', sorted(BAD_FILES))
def test_bad_parameter_file_is_refused_by_cli_and_node(case, tmp_path, spawn):
    text, name = BAD_FILES[case]
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    cli = subprocess.run([sys.executable, '-m', 'panto_sim.cli.main', 'simulate', '--params',
                          str(path), '--out', str(tmp_path / 'run.csv')],
                         capture_output=True, text=True, timeout=120)
    output = cli.stdout + cli.stderr
    assert cli.returncode != 0
    assert 'Traceback' not in output, output
    lines = error_lines(output)
    assert len(lines) == 1 and name in lines[0], output
    assert not (tmp_path / 'run.csv').exists()
    if case == 'missing':       # a ROS node takes the reference value
        return
    node = spawn(node_cmd('panto_sim', 'simulator', params_file=str(path)))
    out, err = node.communicate(timeout=120)
    assert node.returncode != 0
    assert 'Traceback' not in out + err, out + err
    lines = error_lines(out + err)
    assert lines and name in lines[-1], out + err


#: node -> (a good single override, a value left at its default, a bad override, the
#: parameter the bad one names)
SINGLE_OVERRIDES = {
    ('panto_sim', 'simulator'): (('k3', 12000.0), ('k1', 50000.0), 'm5:=-1.0', 'm5'),
    ('panto_sim', 'catenary'): (('S1', 0.02), ('S2', 0.001), 'f1:=-1.0', 'f1'),
    ('panto_control', 'feedforward'): (('duration', 5.0), ('dt', 0.02), 'dt:=-1.0', 'dt'),
    ('panto_control', 'contact_force_pid'): (('dt', 0.01), ('setpoint', -30.0), 'dt:=-1.0',
                                             'dt'),
}


@pytest.mark.parametrize('node', sorted(SINGLE_OVERRIDES))
def test_nodes_default_to_the_reference_set_and_take_single_overrides(node, spawn):
    """`ros2 run <pkg> <node> --ros-args -p k3:=12000.0` without a file: the reference set
    with that one value; a bad value is refused by its own rule."""
    from panto_sim.hil.orchestrate import executable

    (name, value), (default_name, default), bad, bad_name = SINGLE_OVERRIDES[node]
    cmd = [executable(*node), '--ros-args', '-p', f'{name}:={value!r}']
    if node[1] == 'simulator':
        cmd += ['-p', 'startup_timeout:=60.0']
    proc = spawn(cmd)
    get = spawn([sys.executable, '-c', GET_PARAMETER, f'/{node[1]}', name, default_name])
    out, err = get.communicate(timeout=90)
    os.killpg(proc.pid, signal.SIGINT)
    proc.communicate(timeout=30)
    assert get.returncode == 0, out + err
    got, untouched = (float(x) for x in out.split()[-2:])
    assert got == value and untouched == default
    refused = spawn([executable(*node), '--ros-args', '-p', bad])
    out, err = refused.communicate(timeout=60)
    assert refused.returncode != 0 and 'Traceback' not in out + err, out + err
    assert bad_name in error_lines(out + err)[-1], out + err


GET_PARAMETER = '''
import sys, time, rclpy
from rcl_interfaces.srv import GetParameters
rclpy.init()
node = rclpy.create_node('param_reader')
client = node.create_client(GetParameters, sys.argv[1] + '/get_parameters')
deadline = time.time() + 30
while not client.wait_for_service(timeout_sec=0.2):
    if time.time() > deadline:
        sys.exit('no parameter service')
future = client.call_async(GetParameters.Request(names=sys.argv[2:]))
rclpy.spin_until_future_complete(node, future, timeout_sec=10)
print(*(v.double_value for v in future.result().values))
'''


def test_runtime_parameter_changes_are_checked(spawn, tmp_path):
    listener = Listener(TOPICS)
    client = listener.node.create_client(SetParameters, '/simulator/set_parameters')

    def set_parameter(name, value):
        if isinstance(value, float):
            pv = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
        else:
            pv = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value)
        future = client.call_async(SetParameters.Request(
            parameters=[ParameterMsg(name=name, value=pv)]))
        assert listener.wait_for(future.done, 60)
        return future.result().results[0]

    try:
        # long enough to outlast the calls on a busy machine; made to finish fast below
        simulator, _, logs = start_run(spawn, tmp_path, 0.001, 60.0, mode='realtime')
        assert client.wait_for_service(timeout_sec=20)
        assert listener.wait_for(lambda: listener.messages['/pantograph/state'], 20)
        read_only = set_parameter('k1', 1.0)
        assert not read_only.successful and 'read-only' in read_only.reason.lower()
        bad_policy = set_parameter('timeout_policy', 'retry')
        assert not bad_policy.successful and 'timeout_policy' in bad_policy.reason
        bad_range = set_parameter('real_time_factor', -1.0)
        assert not bad_range.successful
        faster = set_parameter('real_time_factor', 2.0)
        assert faster.successful
        # read back: the accepted change took effect, the refused ones changed nothing
        getter = listener.node.create_client(GetParameters, '/simulator/get_parameters')
        future = getter.call_async(GetParameters.Request(
            names=['real_time_factor', 'k1', 'timeout_policy']))
        assert listener.wait_for(future.done, 60)
        rtf, k1, policy = future.result().values
        assert rtf.double_value == 2.0
        assert k1.double_value == 50000.0 and policy.string_value == 'hold'
        assert set_parameter('real_time_factor', 1000.0).successful     # the rest at once
        finish(simulator, logs, timeout=120)
        assert listener.wait_for(lambda: any(
            kv.key == 'step' and kv.value == '60000' for msg in listener.messages['/diagnostics']
            for kv in msg.status[0].values), 30)
    finally:
        listener.close()


def test_bad_commands_never_reach_the_integrator(spawn, tmp_path):
    """NaN/Inf rejected (policy applies), beyond u_max saturated, stale stamps ignored."""
    params = load_parameters().replace(duration=1.0)
    plan = {5: float('nan'), 6: 5e6, 7: -5e6, 8: float('inf')}

    def answer(listener, msg):
        command = ActuatorCommand()
        command.header.stamp = msg.header.stamp
        command.step = msg.step
        command.force = plan.get(msg.step, 10.0 + msg.step)
        listener.publishers['/pantograph/command'].publish(command)
        if msg.step == 20:                       # a late duplicate for a past step
            stale = ActuatorCommand()
            stale.header.stamp.sec, stale.header.stamp.nanosec = 0, 60_000_000
            stale.force = 999.0
            listener.publishers['/pantograph/command'].publish(stale)

    listener = Listener(TOPICS, on_message={'/contact_force': answer},
                        publishers={'/pantograph/command': ActuatorCommand})
    try:
        simulator, _, logs = start_run(spawn, tmp_path, params.dt, params.duration,
                                       controller='external', command_timeout=0.2,
                                       u_max=500.0)
        finish(simulator, logs)
        assert listener.wait_for(lambda: len(listener.messages['/pantograph/state']) >= 51)
    finally:
        listener.close()
    u = {m.step: m.u for m in listener.messages['/pantograph/state']}
    assert all(np.isfinite(list(u.values())))
    assert u[5] == u[4] == 14.0                  # NaN rejected: held (policy hold)
    assert u[6] == 500.0 and u[7] == -500.0      # saturated to u_max
    assert u[8] == -500.0                        # Inf rejected: held
    assert u[21] == 31.0                         # the stale command changed nothing
    values = {kv.key: kv.value for kv in listener.messages['/diagnostics'][-1].status[0].values}
    assert int(values['commands_rejected_nonfinite']) == 2
    assert int(values['commands_saturated']) == 2
    assert int(values['commands_missed']) == 2
    assert int(values['commands_stale']) >= 1


def test_numerical_failure_stops_with_step_time_and_cause(spawn, tmp_path):
    """A stiffness the step cannot resolve: the run stops, names step/time, ERROR status."""
    bad = tmp_path / 'stiff.yaml'
    bad.write_text(REFERENCE_YAML.replace('k3: 10000.0', 'k3: 1000000000.0'))
    listener = Listener(TOPICS)
    try:
        log = open(tmp_path / 'catenary.log', 'w+', encoding='utf-8')
        spawn(node_cmd('panto_sim', 'catenary', params_file=str(bad), use_sim_time=True),
              stdout=log, stderr=log)
        failing = spawn(node_cmd('panto_sim', 'simulator', params_file=str(bad),
                                 wait_for_subscribers=1))
        out, err = failing.communicate(timeout=60)
        assert listener.wait_for(lambda: listener.messages['/diagnostics'], 5)
    finally:
        listener.close()
    assert failing.returncode == 1
    line = error_lines(out + err)[-1]
    assert 'step' in line and 't = ' in line and ('non-finite' in line or 'Newton' in line)
    final = listener.messages['/diagnostics'][-1].status[0]
    assert final.level == final.ERROR
    steps = sorted({m.step for m in listener.messages['/pantograph/state']})
    assert steps == list(range(len(steps)))     # every state up to the failure published
    assert 0 < len(steps) < 100                 # it stopped early


def ramp(k):
    """The test feedforward: u_k = 20 + k/1000 N, so every step's command is distinct."""
    return 20.0 + k / 1000.0


@pytest.fixture
def feedforward_1ms(tmp_path):
    path = tmp_path / 'ff_1ms.csv'
    Feedforward(dt=0.001, u=ramp(np.arange(5000))).write(str(path))
    return str(path)


def thread_scheduling(pid):
    """{(policy, priority)} of every thread of process ``pid``, read by the kernel's ids."""
    found = set()
    for tid in os.listdir(f'/proc/{pid}/task'):
        try:
            tid = int(tid)
            found.add((os.sched_getscheduler(tid), os.sched_getparam(tid).sched_priority))
        except OSError:            # the thread ended meanwhile
            pass
    return found


def test_realtime_priority_reaches_every_thread_of_the_plant_and_its_feeders(
        spawn, tmp_path, feedforward_1ms):
    """Simulator at SCHED_FIFO 20, catenary and controller at 19: every thread, the DDS
    threads included (a starved feeder stalls the prioritized plant)."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except OSError:
        pytest.skip('SCHED_FIFO not permitted here (needs root or CAP_SYS_NICE)')
    simulator, procs, logs = start_run(spawn, tmp_path, 0.001, 5.0, controller='feedforward',
                                       feedforward=feedforward_1ms, mode='realtime',
                                       realtime_priority=20, wait_for_subscribers=0,
                                       peer_params={'realtime_priority': 19})
    expected = {simulator.pid: 20, procs['catenary'].pid: 19, procs['feedforward'].pid: 19}
    seen = {}
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and simulator.poll() is None:
        for pid in expected:
            if pid not in seen and (os.SCHED_FIFO, expected[pid]) in thread_scheduling(pid):
                seen[pid] = thread_scheduling(pid)
        if len(seen) == len(expected):
            break
        time.sleep(0.05)
    assert set(seen) == set(expected), {name: log.read() for name, log in logs.items()}
    for pid, priority in expected.items():
        assert seen[pid] == {(os.SCHED_FIFO, priority)}, (pid, seen[pid])
    finish(simulator, logs, timeout=60)


@pytest.mark.parametrize('middleware_priority', [0, 3])
def test_a_nice_value_and_a_middleware_priority_reach_the_threads_of_a_feeder(
        spawn, tmp_path, feedforward_1ms, middleware_priority):
    """A feedforward with ``nice`` -10: every thread (the DDS threads too) at normal
    scheduling and nice -10; with ``middleware_priority`` 3 every Fast DDS thread (named
    ``dds.*``) SCHED_FIFO 3 and every other thread (the node's: the main thread, rclpy's) at
    normal scheduling and nice -10. Read from the kernel by thread id."""
    nice = -10
    try:
        os.setpriority(os.PRIO_PROCESS, 0, -1)
        os.setpriority(os.PRIO_PROCESS, 0, 0)
        if middleware_priority:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except OSError:
        pytest.skip('a negative nice value or SCHED_FIFO is not permitted here (needs '
                    'CAP_SYS_NICE)')
    log = open(tmp_path / 'feedforward.log', 'w+', encoding='utf-8')
    node = spawn(node_cmd('panto_control', 'feedforward', feedforward_file=feedforward_1ms,
                          dt=0.001, duration=5.0, nice=nice,
                          middleware_priority=middleware_priority), stdout=log, stderr=log)

    def scheduling():
        """{thread id: (name, policy, nice value or SCHED_FIFO priority)}."""
        found = {}
        for tid in os.listdir(f'/proc/{node.pid}/task'):
            try:
                with open(f'/proc/{node.pid}/task/{tid}/comm', encoding='utf-8') as stream:
                    name = stream.read().strip()
                tid = int(tid)
                policy = os.sched_getscheduler(tid)
                found[tid] = (name, policy, os.sched_getparam(tid).sched_priority
                              if policy == os.SCHED_FIFO else
                              os.getpriority(os.PRIO_PROCESS, tid))
            except OSError:        # the thread ended meanwhile
                pass
        return found

    done = 'for the node\'s' if middleware_priority else f'nice {nice} for every thread'
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and node.poll() is None:
        log.seek(0)
        if done in log.read():
            break
        time.sleep(0.05)
    log.seek(0)
    assert node.poll() is None, log.read()
    found = scheduling()
    assert found.pop(node.pid)[1:] == (os.SCHED_OTHER, nice), log.read()
    dds = {value[1:] for value in found.values() if value[0].startswith('dds.')}
    rest = {value[1:] for value in found.values() if not value[0].startswith('dds.')}
    if middleware_priority:
        assert dds == {(os.SCHED_FIFO, middleware_priority)}, (found, log.read())
        assert rest == {(os.SCHED_OTHER, nice)}, (found, log.read())
    else:
        assert dds | rest == {(os.SCHED_OTHER, nice)}, (found, log.read())
    node.send_signal(signal.SIGINT)
    node.wait(timeout=30)


@pytest.mark.parametrize('policy', ['hold', 'zero', 'stop'])
def test_controller_killed_in_lockstep(spawn, tmp_path, feedforward_1ms, policy):
    listener = Listener(TOPICS)
    try:
        simulator, procs, logs = start_run(spawn, tmp_path, 0.001, 5.0, controller='feedforward',
                                           feedforward=feedforward_1ms, timeout_policy=policy,
                                           command_timeout=0.3)
        assert listener.wait_for(lambda: len(listener.messages['/pantograph/state']) > 500, 30)
        procs['feedforward'].send_signal(signal.SIGKILL)
        code = wait_all([simulator], 120)[0]
        assert listener.wait_for(lambda: listener.messages['/diagnostics'], 5)
    finally:
        listener.close()
    states = sorted(listener.messages['/pantograph/state'], key=lambda m: m.step)
    values = {kv.key: kv.value for kv in listener.messages['/diagnostics'][-1].status[0].values}
    assert int(values['commands_missed']) >= 1
    if policy == 'stop':
        assert code == 1
        assert states[-1].step < 5000
        return
    assert code == 0
    assert states[-1].step == 5000                # the run completed
    assert all(m.u == ramp(m.step) for m in states[:400])
    used = [m for m in states[:-1] if m.u == ramp(m.step)]
    last_used = used[-1]                          # the last command the controller sent
    after = states[last_used.step + 1:-1]
    assert after, 'the controller was killed after the last step'
    held = last_used.u if policy == 'hold' else 0.0
    assert all(m.u == held for m in after)


def test_controller_killed_in_realtime(spawn, tmp_path, feedforward_1ms):
    listener = Listener(TOPICS)
    try:
        simulator, procs, logs = start_run(spawn, tmp_path, 0.001, 5.0, controller='feedforward',
                                           feedforward=feedforward_1ms, mode='realtime',
                                           command_timeout=0.1)
        assert listener.wait_for(lambda: len(listener.messages['/pantograph/state']) > 1000, 30)
        procs['feedforward'].send_signal(signal.SIGKILL)
        finish(simulator, logs, timeout=60)
        assert listener.wait_for(lambda: len(listener.messages['/pantograph/state']) >= 5001, 5)
    finally:
        listener.close()
    states = sorted(listener.messages['/pantograph/state'], key=lambda m: m.step)
    assert [m.step for m in states] == list(range(5001))
    last_sent = max(m.u for m in states)           # the ramp's last value before the kill
    assert 20.5 < last_sent < 25.0
    assert states[-1].u == last_sent               # kept running on the last command
    final = listener.messages['/diagnostics'][-1].status[0]
    values = {kv.key: kv.value for kv in final.values}
    assert int(values['commands_missed']) > 0 and final.level == final.WARN


@pytest.mark.parametrize('mode', ['lockstep', 'realtime'])
def test_catenary_killed_mid_run(spawn, tmp_path, mode):
    listener = Listener(TOPICS)
    try:
        simulator, procs, logs = start_run(spawn, tmp_path, 0.001, 5.0, support_timeout=0.3,
                                           mode=mode)
        assert listener.wait_for(lambda: len(listener.messages['/pantograph/state']) > 500, 30)
        procs['catenary'].send_signal(signal.SIGKILL)
        finish(simulator, logs, timeout=120)
        assert listener.wait_for(lambda: len(listener.messages['/pantograph/state']) >= 5001, 5)
    finally:
        listener.close()
    states = sorted(listener.messages['/pantograph/state'], key=lambda m: m.step)
    assert states[-1].step == 5000
    # hold: the support stays at its last value, with zero velocity
    assert states[-1].s == states[-2].s and states[-1].s_dot == 0.0
    values = {kv.key: kv.value for kv in listener.messages['/diagnostics'][-1].status[0].values}
    assert int(values['support_missed']) > 0


@pytest.mark.usefixtures('ros_env')   # starts ROS processes: the ros set
def test_simulator_sigint_shuts_everything_down_and_finalizes_the_recording(tmp_path):
    """SIGINT to the simulator mid-run: all nodes exit, the MCAP is finalized."""
    from panto_sim.recording.reader import open_run
    env = dict(os.environ)
    proc = subprocess.Popen([sys.executable, '-m', 'panto_sim.cli.main', 'run', '--dt', '0.001',
                             '--duration', '30', '--record', str(tmp_path), '--name', 'cut'],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    log = tmp_path / 'logs' / 'cut' / 'simulator.log'
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not (log.exists() and 'first step' in log.read_text()):
        time.sleep(0.2)
    time.sleep(2.0)
    children = [int(pid) for pid in subprocess.run(
        ['pgrep', '-P', str(proc.pid)], capture_output=True, text=True).stdout.split()]
    names = {pid: open(f'/proc/{pid}/cmdline').read() for pid in children}
    simulator = [pid for pid, cmd in names.items() if 'lib/panto_sim/simulator' in cmd]
    assert len(simulator) == 1 and len(children) == 3, names     # recorder, catenary, sim
    os.kill(simulator[0], signal.SIGINT)
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 0, out
    run = open_run(str(tmp_path / 'cut.mcap'))          # summary present: finalized
    steps = [m.step for m in run.decoded('/pantograph/state')]
    assert 100 < len(steps) < 30001
    assert steps == list(range(len(steps)))             # nothing lost up to the signal
    assert run.counts['/contact_force'] >= len(steps) - 1
    for pid in children:                                 # every node has exited
        assert not os.path.exists(f'/proc/{pid}') or \
            open(f'/proc/{pid}/stat').read().split()[2] == 'Z', (pid, names[pid])


def test_feedforward_file_errors_are_clear(tmp_path):
    cases = {
        'columns': ('time,force\n0,1\n', 'header'),
        'nonmonotonic': ('t,u\n0,1\n0.02,2\n0.01,3\n', 'not increasing'),
        'nonuniform': ('t,u\n0,1\n0.02,2\n0.05,3\n', 'not uniform'),
        'text': ('t,u\n0,1\n0.02,abc\n', 'row 2'),
        'nan': ('t,u\n0,1\n0.02,nan\n', 'non-finite'),
        'truncated': ('# panto-feedforward {"dt": 0.02, "steps": 5}\nt,u\n0,1\n0.02,2\n',
                      'truncated'),
    }
    for name, (text, words) in cases.items():
        path = tmp_path / f'{name}.csv'
        path.write_text(text)
        with pytest.raises(FeedforwardFileError, match=words):
            read_feedforward(str(path))
    good = tmp_path / 'good.csv'
    Feedforward(dt=0.02, u=np.ones(100)).write(str(good))
    with pytest.raises(FeedforwardFileError, match='dt'):
        read_feedforward(str(good)).check_fits(0.03, 1.0)   # 0.02 s is no multiple of 0.03 s
    with pytest.raises(FeedforwardFileError, match='covers'):
        read_feedforward(str(good)).check_fits(0.02, 10.0)


@pytest.mark.slow
@pytest.mark.usefixtures('ros_env')   # starts ROS processes: the ros set
def test_sixty_second_lockstep_run_with_recorder_loses_nothing(tmp_path):
    """60 s at dt = 1 ms with the recorder: every message of every topic is in the file."""
    from panto_sim.recording.reader import open_run
    result = subprocess.run([sys.executable, '-m', 'panto_sim.cli.main', 'run', '--dt', '0.001',
                             '--duration', '60', '--controller', 'pid', '--record',
                             str(tmp_path), '--name', 'long'],
                            capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout + result.stderr
    run = open_run(str(tmp_path / 'long.mcap'))
    assert run.counts['/pantograph/state'] == 60001
    assert run.counts['/contact_force'] == 60001
    assert run.counts['/catenary/support'] == 60000
    assert run.counts['/pantograph/command'] >= 60000
    steps = np.array([m.step for m in run.decoded('/contact_force')])
    assert np.array_equal(steps, np.arange(60001))
    recorder_log = (tmp_path / 'logs' / 'long' / 'recorder.log').read_text()
    assert 'error' not in recorder_log.lower(), recorder_log


@pytest.mark.usefixtures('ros_env')   # starts ROS processes: the ros set
def test_two_runs_on_different_domains_do_not_interfere(tmp_path):
    """Two lockstep runs at once, different controllers and domains, each as if alone."""
    from panto_sim.hil.orchestrate import allocate_domain
    from panto_sim.recording.reader import open_run
    (domain_a, lock_a), (domain_b, lock_b) = allocate_domain(), allocate_domain()
    lock_a.close()          # two different free domains; each run takes its own lock
    lock_b.close()
    runs = {}
    for name, controller, domain in (('a', 'none', domain_a), ('b', 'feedforward', domain_b)):
        runs[name] = subprocess.Popen(
            [sys.executable, '-m', 'panto_sim.cli.main', 'run', '--controller', controller,
             '--domain-id', str(domain), '--record', str(tmp_path / name), '--name', 'run'],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    for proc in runs.values():
        out, _ = proc.communicate(timeout=300)
        assert proc.returncode == 0, out
    params = load_parameters()
    ff = read_feedforward(os.path.join(
        os.path.dirname(__import__('panto_control').__file__), '..', 'config',
        'feedforward_reference.csv'))
    expected = {'a': simulate(params).contact_force,
                'b': simulate(params, u=ff.u[:params.steps]).contact_force}
    for name in runs:
        run = open_run(str(tmp_path / name / 'run.mcap'))
        forces = np.array([m.force for m in run.decoded('/contact_force')])
        assert forces.shape == (501,)
        assert np.abs(forces - expected[name]).max() <= 1e-6


@pytest.mark.usefixtures('ros_env')   # starts ROS processes: the ros set
def test_panto_run_survives_a_killed_controller_and_records_it(tmp_path):
    """Through `panto run`: the controller dies mid-run, the run and its recording complete."""
    from panto_sim.recording.reader import open_run
    ff = tmp_path / 'ff.csv'
    Feedforward(dt=0.001, u=ramp(np.arange(5000))).write(str(ff))
    proc = subprocess.Popen([sys.executable, '-m', 'panto_sim.cli.main', 'run', '--dt', '0.001',
                             '--duration', '5', '--controller', 'feedforward', '--feedforward',
                             str(ff), '--command-timeout', '0.3', '--record', str(tmp_path),
                             '--name', 'cut'],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    log = tmp_path / 'logs' / 'cut' / 'simulator.log'
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (log.exists() and 'first step' in log.read_text()):
        time.sleep(0.05)
    assert proc.poll() is None, proc.stdout.read()

    def child(executable):
        children = subprocess.run(['pgrep', '-P', str(proc.pid)], capture_output=True,
                                  text=True).stdout.split()
        pids = [int(pid) for pid in children
                if executable in open(f'/proc/{pid}/cmdline').read()]
        assert len(pids) == 1, (executable, children)
        return pids[0]

    # the plant is frozen while the controller dies: the controller publishes only up to
    # the newest tick + its lookahead, so it still has commands to send (checked below)
    simulator = child('lib/panto_sim/simulator')
    os.kill(simulator, signal.SIGSTOP)
    try:
        os.kill(child('lib/panto_control/feedforward'), signal.SIGKILL)
    finally:
        os.kill(simulator, signal.SIGCONT)
    out, _ = proc.communicate(timeout=300)
    assert proc.returncode == 0, out
    assert 'node feedforward exited' in out and 'timeout policy' in out
    run = open_run(str(tmp_path / 'cut.mcap'))
    assert run.counts['/pantograph/state'] == 5001                 # the run completed
    final = list(run.decoded('/diagnostics'))[-1].status[0]
    values = {kv.key: kv.value for kv in final.values}
    assert run.counts['/pantograph/command'] < 5000                # it had commands left
    assert int(values['commands_missed']) > 0
