"""Recording (MCAP), recovery, replay, resimulation, Rerun rendering and the run report.

The recorded runs come from ``tests/run_emulator.py``, which publishes what the node set
publishes in a lockstep run (trajectory computed with the project's integrator), so the
recorder, the readers and ``resimulate`` are tested independently of the simulator node.
Multi-process tests use the run's isolated ROS domain (see conftest.py).
"""

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from helpers import PANTO, REPO, panto
from hil_helpers import Listener

from panto_msgs.msg import ContactForce

EMULATOR = str(REPO / 'tests' / 'run_emulator.py')
ALL_TOPICS = ['/pantograph/state', '/contact_force', '/catenary/support',
              '/pantograph/command', '/diagnostics', '/pantograph/run_info', '/clock']


# ------------------------------------------------------------------------------ helpers
class Procs:
    """Child processes in their own process groups, stopped at the end."""

    def __init__(self, env):
        self.env = env
        self.procs = []

    def start(self, cmd, **kwargs):
        kwargs.setdefault('stdout', subprocess.PIPE)
        kwargs.setdefault('stderr', subprocess.PIPE)
        kwargs.setdefault('text', True)
        proc = subprocess.Popen(cmd, env=self.env, cwd=str(REPO), start_new_session=True,
                                **kwargs)
        self.procs.append(proc)
        return proc

    def stop_all(self):
        for proc in reversed(self.procs):
            if proc.poll() is None:
                try:
                    os.killpg(proc.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                proc.wait()


def recorder_cmd(output, topics=ALL_TOPICS, controller='sine', feedforward=None,
                 flush_period=None):
    cmd = [sys.executable, '-m', 'panto_sim.nodes.recorder', '--ros-args',
           '-p', f'output:={output}', '-p', f'topics:={json.dumps(list(topics))}',
           '-p', f'controller:={controller}']
    if feedforward:
        cmd += ['-p', f'feedforward_file:={feedforward}']
    if flush_period:
        cmd += ['-p', f'flush_period:={flush_period}']
    return cmd


def emulator_cmd(steps, dt, rate, controller='sine', hold=False, wait_clock=True,
                 keep_all=True):
    """The emulator's command line; its publishers keep all samples by default (see the
    load test: a packet lost under CPU contention is then repaired, never dropped)."""
    cmd = [sys.executable, EMULATOR, '--steps', str(steps), '--dt', str(dt), '--rate',
           str(rate), '--controller', controller]
    return cmd + (['--hold'] if hold else []) + (['--wait-clock'] if wait_clock else []) \
        + (['--keep-all'] if keep_all else [])


def read_json_line(proc, key, timeout=60.0):
    """Next stdout JSON line of ``proc`` holding ``key`` (fails on timeout/exit)."""
    import selectors

    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if not sel.select(timeout=0.5):
            if proc.poll() is not None:
                break
            continue
        line = proc.stdout.readline()
        if not line:
            break
        try:
            value = json.loads(line)
        except ValueError:
            continue
        if key in value:
            return value
    raise AssertionError(f'no {key!r} line from {proc.args[:3]} (rc={proc.poll()}): '
                         f'{proc.stderr.read() if proc.poll() is not None else ""}')


def closed_line(stderr_text):
    """The recorder's shutdown summary line."""
    lines = [line for line in stderr_text.splitlines() if 'closed ' in line]
    assert lines, f'recorder did not report closing its file:\n{stderr_text}'
    return lines[-1]


def stop(proc, sig=signal.SIGINT, timeout=30.0):
    os.killpg(proc.pid, sig)
    out, err = proc.communicate(timeout=timeout)
    return proc.returncode, out, err


def write_feedforward(path, steps, dt):
    sys.path.insert(0, str(REPO / 'tests'))
    from run_emulator import command_law

    from panto_sim.formats.feedforward import Feedforward

    Feedforward(dt=dt, u=np.array([command_law(k, dt) for k in range(steps)]),
                metadata={'source': 'test'}).write(str(path))


# ------------------------------------------------------------------------------ fixtures
STEPS, DT = 500, 0.02


@pytest.fixture(scope='module')
def recorded(tmp_path_factory, ros_env):
    """A lockstep-like run of 500 steps recorded with every topic, /clock included."""
    directory = tmp_path_factory.mktemp('recorded')
    output = directory / 'run.mcap'
    feedforward = directory / 'u.csv'
    write_feedforward(feedforward, STEPS, DT)
    procs = Procs(ros_env)
    try:
        rec = procs.start(recorder_cmd(output, feedforward=feedforward))
        emu = procs.start(emulator_cmd(STEPS, DT, rate=1000))
        read_json_line(emu, 'ready')
        published = read_json_line(emu, 'counts')['counts']
        emu.wait(timeout=30)
        time.sleep(0.5)
        code, _, err = stop(rec)
    finally:
        procs.stop_all()
    assert code == 0, err
    return {'path': str(output), 'published': published, 'log': err,
            'feedforward': str(feedforward)}


# ------------------------------------------------------------------------------ ROS-free
def test_message_definition_is_rosbag2_concatenation():
    from panto_sim.recording.definitions import DELIMITER, message_definition

    text = message_definition('panto_msgs/msg/ContactForce')
    share = Path(os.environ['PANTO_ROOT']) / 'ros2_ws/install/panto_msgs/share/panto_msgs/msg'
    assert text.startswith((share / 'ContactForce.msg').read_text())
    sections = text.split('\n' + DELIMITER)
    assert [s.split('\n', 1)[0] for s in sections[1:]] == [
        'MSG: std_msgs/Header', 'MSG: builtin_interfaces/Time']
    diag = message_definition('diagnostic_msgs/msg/DiagnosticArray')
    assert 'MSG: diagnostic_msgs/DiagnosticStatus' in diag
    assert 'MSG: diagnostic_msgs/KeyValue' in diag


def test_stamp_read_from_cdr_bytes_and_qos_yaml():
    from builtin_interfaces.msg import Time
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock

    from panto_msgs.msg import PantographState
    from panto_sim.recording.definitions import cdr_stamp_ns, type_hash
    from panto_sim.recording.qos import parse_qos_profiles, qos_dict, qos_profiles_yaml

    msg = PantographState(step=7)
    msg.header.stamp = Time(sec=12, nanosec=345_678_901)
    assert cdr_stamp_ns(serialize_message(msg)) == 12_345_678_901
    assert cdr_stamp_ns(serialize_message(Clock(clock=Time(sec=3, nanosec=5)))) == 3e9 + 5
    profile = qos_dict(depth=1000, durability='TRANSIENT_LOCAL')
    assert parse_qos_profiles(qos_profiles_yaml([profile])) == [profile]
    assert type_hash('panto_msgs/msg/PantographState').startswith('RIHS01_')


# ------------------------------------------------------------------------------ recording
def test_recorder_logs_counts(recorded):
    line = closed_line(recorded['log'])
    for topic, count in recorded['published'].items():
        assert f'{topic}: {count}' in line


def test_file_is_a_rosbag2_mcap(recorded):
    import yaml
    from mcap.reader import make_reader

    with open(recorded['path'], 'rb') as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        assert reader.get_header().profile == 'ros2'
        schemas = {s.id: s for s in summary.schemas.values()}
        for channel in summary.channels.values():
            assert channel.message_encoding == 'cdr'
            schema = schemas[channel.schema_id]
            assert schema.encoding == 'ros2msg' and re.match(r'^\w+/msg/\w+$', schema.name)
            assert channel.metadata['topic_type_hash'].startswith('RIHS01_')
            qos = yaml.safe_load(channel.metadata['offered_qos_profiles'])
            assert qos[0]['reliability'] == 'reliable'
            expected = 'transient_local' if channel.topic == '/pantograph/run_info' \
                else 'volatile'
            assert qos[0]['durability'] == expected
        assert summary.chunk_indexes and all(c.compression in ('zstd', 'lz4')
                                             for c in summary.chunk_indexes)
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    bag = yaml.safe_load(metadata['rosbag2']['serialized_metadata'])
    assert bag['version'] == 9 and bag['storage_identifier'] == 'mcap'
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in bag['topics_with_message_count']}
    assert counts == recorded['published']
    assert bag['message_count'] == sum(recorded['published'].values())


def test_rosbags_reads_every_message(recorded):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    counts, last = {}, {}
    with AnyReader([Path(recorded['path'])],
                   default_typestore=get_typestore(Stores.EMPTY)) as reader:
        for connection, timestamp, raw in reader.messages():
            msg = reader.deserialize(raw, connection.msgtype)  # types from the file
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
            stamp = getattr(msg, 'header', None) or getattr(msg, 'clock', None)
            if stamp is not None:
                stamp = getattr(stamp, 'stamp', stamp)
                assert timestamp == stamp.sec * 10 ** 9 + stamp.nanosec
                assert timestamp >= last.get(connection.topic, -1)  # monotonic
                last[connection.topic] = timestamp
    assert counts == recorded['published']


def test_mcap_ros2_reads_every_message(recorded):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    counts, steps = {}, {}
    with open(recorded['path'], 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for _, channel, message, msg in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            assert message.log_time == message.publish_time
            if hasattr(msg, 'step'):
                steps.setdefault(channel.topic, []).append(msg.step)
    assert counts == recorded['published']
    assert steps['/pantograph/state'] == list(range(STEPS + 1))
    assert steps['/pantograph/command'] == list(range(STEPS))


def test_rerun_mcap_check_passes(recorded):
    result = subprocess.run(['rerun', 'mcap', 'check', recorded['path']], capture_output=True,
                            text=True, timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr
    rows = [line.split() for line in result.stdout.splitlines()
            if line.strip().startswith(('ok', 'warn', 'error', 'fail'))]
    assert len(rows) == len(ALL_TOPICS) and all(row[0] == 'ok' for row in rows), result.stdout


def test_embedded_parameters_and_feedforward(recorded):
    from panto_sim.model.params import load_parameters
    from panto_sim.recording.reader import open_run
    from panto_sim.recording.writer import sha256_file

    run = open_run(recorded['path'])
    assert run.parameters() == load_parameters(None, dt=DT, duration=STEPS * DT)
    meta = run.run_metadata()
    assert meta['mode'] == 'lockstep' and meta['controller'] == 'sine'
    assert meta['params_digest'] == run.parameters().digest()
    assert meta['feedforward_sha256'] == sha256_file(recorded['feedforward'])
    assert run.attachments['u.csv'] == Path(recorded['feedforward']).read_bytes()


def test_resimulate_reproduces_the_run(recorded):
    result = panto('resimulate', recorded['path'])
    assert result.returncode == 0, result.stdout + result.stderr
    assert 'max |dF| = 0.000e+00 N' in result.stdout
    assert 'recorded /pantograph/command' in result.stdout


def test_resimulate_detects_a_different_run(recorded, tmp_path):
    """Dropping the command stream and the state (whose u is the applied command) changes u:
    the comparison must fail."""
    from panto_sim.recording.reader import open_run
    from panto_sim.recording.writer import Rosbag2McapWriter

    run = open_run(recorded['path'])
    out = tmp_path / 'no_command.mcap'
    writer = Rosbag2McapWriter(str(out))
    topics = {}
    for topic, log_time, data in run.raw_messages():
        if topic in ('/pantograph/command', '/pantograph/state'):
            continue
        if topic not in topics:
            topics[topic] = writer.add_topic(topic, run.topic_type(topic))
        writer.write(topics[topic], data, log_time)
    writer.add_run_metadata(run.metadata['panto_run'])
    writer.close()
    result = panto('resimulate', out)
    assert result.returncode == 1, result.stdout
    assert 'u = 0' in result.stdout and 'FAILED' in result.stdout + result.stderr


def test_rrd_verifies_and_holds_entities_and_timeline(recorded, tmp_path):
    output = tmp_path / 'run.rrd'
    result = panto('rrd', recorded['path'], '-o', output, '--compare', recorded['path'])
    assert result.returncode == 0, result.stdout + result.stderr
    verify = subprocess.run(['rerun', 'rrd', 'verify', str(output)], capture_output=True,
                            text=True, timeout=120)
    assert verify.returncode == 0, verify.stdout + verify.stderr
    def rrd_print(*flags):
        printed = subprocess.run(['rerun', 'rrd', 'print', *flags, str(output)],
                                 capture_output=True, text=True, timeout=120)
        assert printed.returncode == 0, printed.stderr
        return printed.stdout

    text = rrd_print()
    for entity in ['/series/contact_force/run', '/series/s/run', '/series/u/run',
                   '/series/theta1/run', '/series/x_dot/run', '/series/constraint_pos/run',
                   '/series/contact_force/compare', '/mechanism/run/thrust_rod',
                   '/mechanism/run/crank', '/mechanism/run/lower_arm',
                   '/mechanism/run/upper_arm', '/mechanism/run/panhead',
                   '/mechanism/run/support', '/mechanism/run/contact_spring',
                   '/mechanism/run/joints', '/mechanism/compare/upper_arm']:
        assert entity in text, entity
    assert re.search(rf'with {STEPS + 1} rows .* /series/contact_force/run ', text)
    assert re.search(rf'with {STEPS + 1} rows .* /mechanism/run/panhead ', text)
    assert 'index_name: sim_time' in rrd_print('-vv')
    assert 'Blueprint' in text  # the default blueprint is stored in the file


def test_report_prints_statistics_and_writes_plots(recorded, tmp_path):
    import shutil

    run = tmp_path / 'controlled.mcap'
    shutil.copy(recorded['path'], run)
    result = panto('report', run, '--baseline', recorded['path'])
    assert result.returncode == 0, result.stdout + result.stderr
    for text in ('mean F', 'std F (pop.)', 'min / max F', 'mean -/+ 3 sigma',
                 'F > 0 compression', 'lambda_F eq. (93)', '82.064', '-29.570', '2.798'):
        assert text in result.stdout, text
    assert re.search(r'lambda_F eq\. \(93\) \[%\]\s+0\.000\s+82\.064', result.stdout)
    for suffix in ('force', 'histogram'):
        assert (tmp_path / f'controlled_vs_run_report_{suffix}.png').stat().st_size > 1000


@pytest.mark.parametrize('command', ['report', 'resimulate', 'rrd'])
def test_bad_files_give_one_clear_line(command, recorded, tmp_path):
    not_mcap = tmp_path / 'notes.mcap'
    not_mcap.write_text('t,u\n0,1\n')
    truncated = tmp_path / 'cut.mcap'
    truncated.write_bytes(Path(recorded['path']).read_bytes()[:20000])
    cases = {not_mcap: 'not an MCAP file', truncated: 'truncated MCAP file',
             tmp_path / 'missing.mcap': 'no such file'}
    for path, reason in cases.items():
        result = panto(command, path, *(['-o', tmp_path / 'x.rrd'] if command == 'rrd'
                                        else []))
        assert result.returncode == 2, result.stdout
        lines = [line for line in result.stderr.splitlines() if line.strip()]
        assert len(lines) == 1 and reason in lines[0] and 'Traceback' not in result.stderr
    assert 'scripts/panto recover' in panto(command, truncated).stderr


# ------------------------------------------------------------------------------ signals
@pytest.mark.slow
@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_signal_mid_run_leaves_a_complete_file(sig, ros_env, tmp_path):
    from panto_sim.recording.reader import open_run

    output = tmp_path / 'stopped.mcap'
    rate = 250.0  # steps per second of wall time
    procs = Procs(ros_env)
    listener = Listener({'/contact_force': ContactForce})
    try:
        rec = procs.start(recorder_cmd(output))
        emu = procs.start(emulator_cmd(3000, 0.002, rate=rate))
        read_json_line(emu, 'ready')
        forces = listener.messages['/contact_force']
        assert listener.wait_for(lambda: len(forces) >= 2 * rate, 120)
        published_before = len(forces)      # seen by another subscriber before the signal
        code, _, err = stop(rec, sig)
    finally:
        listener.close()
        procs.stop_all()
    assert code == 0, err
    run = open_run(str(output))  # complete: has its summary
    for topic in ('/pantograph/state', '/contact_force', '/catenary/support',
                  '/pantograph/command', '/clock'):
        steps = run.series(topic)['step'] if topic != '/clock' else None
        if steps is not None:  # every message up to the signal: a gap-free prefix
            assert np.array_equal(steps, np.arange(len(steps))), topic
            assert len(steps) >= published_before - 0.1 * rate, (topic, len(steps))
    assert run.parameters().dt == 0.002
    check = subprocess.run(['rerun', 'mcap', 'check', str(output)], capture_output=True,
                           text=True, timeout=120)
    assert check.returncode == 0, check.stdout


@pytest.mark.slow
def test_sigkill_then_recover(ros_env, tmp_path):
    from panto_sim.recording.reader import RunFileError, open_run

    output = tmp_path / 'killed.mcap'
    fixed = tmp_path / 'fixed.mcap'
    rate = 250.0
    procs = Procs(ros_env)
    listener = Listener({'/contact_force': ContactForce})
    try:
        rec = procs.start(recorder_cmd(output, flush_period=0.5))
        emu = procs.start(emulator_cmd(1500, 0.002, rate=rate))
        read_json_line(emu, 'ready')
        forces = listener.messages['/contact_force']
        assert listener.wait_for(lambda: len(forces) >= 2 * rate, 120)
        flushed_by_now = len(forces)     # published; the recorder flushes 4 times before...
        time.sleep(2.0)                  # ...the kill (flush_period = 0.5 s of wall time)
        os.killpg(rec.pid, signal.SIGKILL)
        rec.wait(timeout=10)
        assert read_json_line(emu, 'counts')  # the run itself is unaffected
        assert emu.wait(timeout=30) == 0
    finally:
        listener.close()
        procs.stop_all()
    with pytest.raises(RunFileError, match='truncated'):
        open_run(str(output))
    result = panto('recover', output, '-o', fixed)
    assert result.returncode == 0, result.stdout + result.stderr
    run = open_run(str(fixed))
    steps = run.series('/pantograph/state')['step']
    assert np.array_equal(steps, np.arange(len(steps)))
    # flushed every 0.5 s: what was published 2 s before the kill is in the file
    assert len(steps) >= flushed_by_now, (len(steps), flushed_by_now)
    assert run.parameters().dt == 0.002  # panto_run metadata survived
    check = subprocess.run(['rerun', 'mcap', 'check', str(fixed)], capture_output=True,
                           text=True, timeout=120)
    assert check.returncode == 0, check.stdout


# ------------------------------------------------------------------------------ replay
LISTENER = r'''
import json, sys, time
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy
from panto_msgs.msg import ContactForce
from rosgraph_msgs.msg import Clock
expected = int(sys.argv[1])
rclpy.init()
node = rclpy.create_node('replay_listener')
qos = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_LAST,
                 reliability=ReliabilityPolicy.RELIABLE)
forces, clocks = [], []
node.create_subscription(ContactForce, '/contact_force', lambda m, info: forces.append(
    (info['source_timestamp'] * 1e-9, m.step, m.header.stamp.sec * 10**9 + m.header.stamp.nanosec,
     m.force, time.time())), qos)
node.create_subscription(Clock, '/clock', lambda m: clocks.append(
    (time.monotonic(), m.clock.sec * 10**9 + m.clock.nanosec)), qos)
print(json.dumps({'ready': True}), flush=True)
deadline = time.monotonic() + 120
while len(forces) < expected and time.monotonic() < deadline:
    rclpy.spin_once(node, timeout_sec=0.05)
end = time.monotonic() + 0.5
while time.monotonic() < end:
    rclpy.spin_once(node, timeout_sec=0.05)
print(json.dumps({'forces': forces, 'clocks': clocks}), flush=True)
rclpy.try_shutdown()
'''
#: Replay timing tolerance [s]: message i is published (its DDS source timestamp) at
#: t0 + (t_i - t_first) / rate within this for the median message, and for the median of
#: the last tenth (a player descheduled by a loaded machine publishes late, 62 ms measured at
#: load 10, which no player can prevent; it must catch up afterwards instead of shifting its
#: schedule); t0 is fitted (median offset). The max and p99 are printed, not asserted: they
#: measure the machine's load.
REPLAY_TOLERANCE = 0.005


@pytest.mark.slow
def test_replay_keeps_order_spacing_and_publishes_clock(recorded, ros_env):
    from panto_sim.recording.reader import open_run

    rate = 2.0
    recorded_force = open_run(recorded['path']).series('/contact_force')
    procs = Procs(ros_env)
    try:
        listener = procs.start([sys.executable, '-c', LISTENER, str(STEPS + 1)])
        read_json_line(listener, 'ready')
        player = procs.start([*PANTO, 'replay', recorded['path'], '--rate', str(rate),
                              '--topics', '/contact_force', '--clock',
                              '--wait-for-subscribers', '1'])
        received = read_json_line(listener, 'forces', timeout=120)
        assert player.wait(timeout=60) == 0, player.stderr.read()
    finally:
        procs.stop_all()
    forces = np.array(received['forces'])
    assert len(forces) == STEPS + 1
    assert np.array_equal(forces[:, 1], np.arange(STEPS + 1))  # in order, none lost
    assert np.array_equal(forces[:, 3], recorded_force['force'])  # bytes unchanged
    wall = forces[:, 0] - forces[0, 0]
    scheduled = (forces[:, 2] - forces[0, 2]) * 1e-9 / rate
    error = np.abs(wall - scheduled - np.median(wall - scheduled))
    assert np.median(error) < REPLAY_TOLERANCE
    assert np.median(error[-len(error) // 10:]) < REPLAY_TOLERANCE       # no drift
    print(f'\nreplay timing error: max {error.max() * 1e3:.2f} ms, '
          f'p99 {np.percentile(error, 99) * 1e3:.2f} ms, median {np.median(error) * 1e3:.2f} ms')
    latency = forces[:, 4] - forces[:, 0]  # receipt after publication (same host clock)
    assert np.median(latency) < 0.05
    clocks = np.array(received['clocks'])
    assert len(clocks) == STEPS + 1
    assert np.all(np.diff(clocks[:, 1]) > 0)
    assert np.array_equal(clocks[:, 1], forces[:, 2])  # /clock follows the message times


# ------------------------------------------------------------------------------ load
@pytest.mark.slow
def test_recorder_keeps_up_with_a_60s_1khz_run(ros_env, tmp_path):
    """60 s at dt = 1 ms at 2000 steps/s: nothing lost, kept up, memory bounded.

    2000 steps/s (10 000 msg/s) is more than twice the rate of the real lockstep node set at
    dt = 1 ms (about 1400 steps/s).  The emulator's publishers keep all samples (a reliable
    KEEP_ALL writer blocks instead of dropping), so that a DDS packet lost under CPU
    contention is repaired instead of falling out of a 1000-sample history before the next
    heartbeat; every published message must be in the file (counts per topic).  Recorded:
    the default topic set (without /clock).
    """
    output = tmp_path / 'load.mcap'
    procs = Procs(ros_env)
    try:
        rec = procs.start(recorder_cmd(output, topics=[t for t in ALL_TOPICS
                                                      if t != '/clock']))
        emu = procs.start(emulator_cmd(60000, 0.001, rate=2000, wait_clock=False))
        read_json_line(emu, 'ready')
        published = read_json_line(emu, 'counts', timeout=300)
        emu.wait(timeout=30)
        code, _, err = stop(rec)
    finally:
        procs.stop_all()
    assert code == 0, err
    line = closed_line(err)
    for topic, count in published['counts'].items():
        if topic != '/clock':
            assert f'{topic}: {count}' in line, (topic, count, line)
    rss = float(re.search(r'peak RSS ([\d.]+) MiB', line).group(1))
    assert rss < 200.0, line
    print(f'\n{line}\npublisher: {sum(published["counts"].values()) / published["elapsed"]:.0f}'
          f' msg/s')


# ------------------------------------------------------------------------------ node set
@pytest.mark.slow
def test_panto_run_recording_is_reproduced_rendered_and_reported(ros_env, tmp_path):
    """Through the real node set: `panto run --record`, then resimulate, rrd and report."""
    if not (REPO / 'ros2_ws/src/panto_sim/panto_sim/cli/run.py').exists():
        pytest.skip('panto run is not available')
    result = subprocess.run([*PANTO, 'run', '--controller', 'feedforward', '--record',
                             str(tmp_path), '--name', 'ff'], cwd=str(REPO), env=ros_env,
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    path = tmp_path / 'ff.mcap'
    from panto_sim.recording.reader import open_run

    run = open_run(str(path))
    meta = run.run_metadata()
    assert meta['controller'] == 'feedforward' and meta['mode'] == 'lockstep'
    assert meta['feedforward_attachment'] in run.attachments
    steps = run.parameters().steps
    assert run.counts['/pantograph/state'] == steps + 1
    assert run.counts['/pantograph/command'] == steps
    resim = panto('resimulate', path)
    assert resim.returncode == 0, resim.stdout
    rrd = panto('rrd', path, '-o', tmp_path / 'ff.rrd')
    assert rrd.returncode == 0, rrd.stdout
    assert subprocess.run(['rerun', 'rrd', 'verify', str(tmp_path / 'ff.rrd')],
                          capture_output=True, timeout=120).returncode == 0
    report = panto('report', path)
    assert report.returncode == 0 and 'std F (pop.)' in report.stdout
