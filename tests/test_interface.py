"""The external-controller contract, against a controller written outside the project.

``tests/outside_controller.py`` is plain Cyclone DDS (no ROS, no panto code) with its own
copy of the documented definitions: ``/contact_force`` in, ``/pantograph/command``
(header, step, force) out. It drives ``panto run --controller external`` (Fast DDS, lockstep)
and the run equals the offline closed loop with the same law bit for bit. A controller with
an incompatible type on the command topic is reported in one line naming the topic and both
types: by the nodes (their logs), by ``panto run`` and in the run's final diagnostics.
"""

import copy
import json
import os
import sys

import numpy as np
import pytest
from helpers import REPO

from panto_sim.ros.interfaces import (
    MARK,
    Endpoint,
    InterfaceWatch,
    installed_hash,
    mismatch,
    watch,
)

sys.path.insert(0, os.path.join(REPO, 'tests'))

COMMAND = 'panto_msgs/msg/ActuatorCommand'


def four_field_hash() -> str:
    """RIHS01 hash of ActuatorCommand with a fourth float64 field ``uplift`` (the definition
    panto shipped for a while), computed by rosidl's own algorithm from the installed one."""
    from ament_index_python.packages import get_package_share_directory
    from rosidl_generator_type_description import calculate_type_hash

    path = os.path.join(get_package_share_directory('panto_msgs'), 'msg',
                        'ActuatorCommand.json')
    with open(path, encoding='utf-8') as stream:
        installed = json.load(stream)
    description = copy.deepcopy(installed['type_description_msg'])
    assert calculate_type_hash(description) == installed['type_hashes'][0]['hash_string']
    fields = description['type_description']['fields']
    assert [f['name'] for f in fields] == ['header', 'step', 'force']   # the contract
    extra = copy.deepcopy(fields[-1])
    extra['name'] = 'uplift'
    fields.append(extra)
    return calculate_type_hash(description)


def test_the_command_message_is_the_documented_three_fields():
    from panto_msgs.msg import ActuatorCommand, UpliftCommand

    assert list(ActuatorCommand.get_fields_and_field_types()) == ['header', 'step', 'force']
    assert list(UpliftCommand.get_fields_and_field_types()) == ['header', 'step', 'uplift']
    assert installed_hash(COMMAND).startswith('RIHS01_')
    assert installed_hash(COMMAND) != four_field_hash()


def test_a_mismatch_line_names_the_topic_and_both_types():
    ours = installed_hash(COMMAND)
    same = Endpoint('/pantograph/command', 'publisher', '/pi', COMMAND, ours)
    foreign = Endpoint('/pantograph/command', 'publisher', '', COMMAND, '')
    assert mismatch(same, COMMAND, ours) is None
    assert mismatch(foreign, COMMAND, ours) is None          # no hash: the name matches
    other = Endpoint('/pantograph/command', 'subscriber', '/pi', 'std_msgs/msg/Float64', '')
    line = mismatch(other, COMMAND, ours)
    assert line == (f'{MARK}/pantograph/command: subscriber /pi uses std_msgs/msg/Float64, '
                    f'panto uses {COMMAND} ({ours[:19]})')
    four = Endpoint('/pantograph/command', 'publisher', '', COMMAND, four_field_hash())
    line = mismatch(four, COMMAND, ours)
    assert line.startswith(f'{MARK}/pantograph/command: publisher a foreign DDS participant')
    assert four_field_hash()[:19] in line and ours[:19] in line and '\n' not in line


def start_run(spawn, tmp_path, duration, *extra):
    run = spawn([sys.executable, '-m', 'panto_sim.cli.main', 'run', '--controller',
                 'external', '--duration', str(duration), '--record', str(tmp_path),
                 '--name', 'outside', *extra])
    line = run.stdout.readline()
    while line and 'waiting for an external controller' not in line:
        line = run.stdout.readline()
    assert line, run.stderr.read()
    return run


def start_controller(spawn, tmp_path, steps, dt, variant='ok', subscribers=2):
    return spawn([sys.executable, os.path.join(REPO, 'tests', 'outside_controller.py'),
                  '--steps', str(steps), '--dt', repr(dt), '--log', str(tmp_path / 'u.txt'),
                  '--variant', variant, '--subscribers', str(subscribers),
                  '--four-field-hash', four_field_hash()])


class GraphNode:
    """A node's graph queries, recorded: one publisher of another type on ``foreign``."""

    def __init__(self, foreign):
        self.foreign, self.asked, self.timers, self.warnings = foreign, [], [], []

    def get_logger(self):
        return self

    def warning(self, line):
        self.warnings.append(line)

    def get_publishers_info_by_topic(self, topic):
        self.asked.append(topic)
        if topic != self.foreign:
            return []
        info = type('Info', (), dict(node_name='pi', node_namespace='/', endpoint_type=1,
                                     topic_type='std_msgs/msg/Float64', endpoint_gid=b'1',
                                     topic_type_hash='INVALID'))
        return [info()]

    def get_subscriptions_info_by_topic(self, topic):
        return []

    def create_timer(self, period, callback):
        self.timers.append((period, callback))


def test_the_graph_watch_asks_one_topic_per_call_and_every_topic_once_a_period():
    """A whole-graph check takes 1-2 ms with a run's endpoints, more than a paced step's
    slack: the watch's timer asks about one topic per call, each topic once per period, and
    reports the foreign publisher on its topic's turn."""
    node = GraphNode('/pantograph/command')
    found = watch(node, period=1.0)
    assert isinstance(found, InterfaceWatch) and len(node.timers) == 1
    topics = list(found.topics)
    assert node.asked == topics and len(found.lines) == 1      # the first check: all
    period, callback = node.timers[0]
    assert period == pytest.approx(1.0 / len(topics))
    node.asked.clear()
    for _ in range(2 * len(topics)):
        callback()
    assert node.asked == 2 * topics                           # one topic per call, in turn
    assert found.lines[0].startswith(f'{MARK}/pantograph/command: publisher /pi uses '
                                     f'std_msgs/msg/Float64')
    assert found.lines == node.warnings                       # reported once


def test_a_cyclone_dds_controller_of_the_documented_type_runs_bit_for_bit(spawn, tmp_path):
    from outside_controller import PiLaw

    from panto_control.controllers.closed_loop import run_closed_loop
    from panto_sim.model.params import load_parameters
    from panto_sim.recording.reader import open_run

    params = load_parameters()
    duration, dt = 1.0, params.dt
    steps = int(round(duration / dt))
    run = start_run(spawn, tmp_path, duration)
    controller = start_controller(spawn, tmp_path, steps, dt, subscribers=2)
    out, err = run.communicate(timeout=300)
    assert run.returncode == 0, out + err
    assert controller.wait(timeout=60) == 0, controller.stderr.read()
    assert f'commands used {steps} missed 0 rejected 0' in out, out
    assert MARK not in out + err and 'warning' not in out, out + err

    sent = np.array([float(x) for x in (tmp_path / 'u.txt').read_text().split()])
    recording = open_run(str(tmp_path / 'outside.mcap'))
    state = recording.series('/pantograph/state', ('u', 'contact_force'))
    offline = run_closed_loop(params, PiLaw(dt=dt), dt=dt, duration=duration)
    assert sent.size == steps and np.array_equal(state['u'][:steps], sent)
    assert np.array_equal(offline.u, sent)                  # the same law, the same bits
    assert np.array_equal(state['contact_force'], offline.force)
    assert np.ptp(sent) > 10.0                              # the controller really acted


def final_diagnostics(path):
    from panto_sim.recording.reader import open_run

    recording = open_run(path)
    last = None
    for _, msg in recording.decoded_with_time('/diagnostics'):
        last = msg
    status = last.status[0]
    return status.message, {v.key: v.value for v in status.values}


@pytest.mark.parametrize('variant, theirs', [
    ('float64', 'std_msgs/msg/Float64'),
    ('four_field', None)])
def test_a_controller_of_an_incompatible_type_is_reported_in_one_line(spawn, tmp_path,
                                                                      variant, theirs):
    duration, dt = 0.2, 0.02
    run = start_run(spawn, tmp_path, duration, '--command-timeout', '0.2')
    controller = start_controller(spawn, tmp_path, int(round(duration / dt)), dt, variant,
                                  subscribers=0)
    out, err = run.communicate(timeout=300)
    controller.kill()
    assert run.returncode == 0, out + err
    if variant == 'four_field':
        theirs = f'{COMMAND} ({four_field_hash()[:19]}, another definition)'
    expected = (f'{MARK}/pantograph/command: publisher a foreign DDS participant (no ROS '
                f'node) uses {theirs}, panto uses {COMMAND} ({installed_hash(COMMAND)[:19]})')
    warnings = [line for line in out.splitlines() if MARK in line]
    assert warnings == [f'panto run: warning: {expected}'], out
    logs = tmp_path / 'logs' / 'outside'
    simulator_log = (logs / 'simulator.log').read_text()
    assert any(line.endswith(f': {expected}') for line in simulator_log.splitlines()
               if '[WARN]' in line), simulator_log
    message, values = final_diagnostics(str(tmp_path / 'outside.mcap'))
    assert expected in message and values['incompatible_type_0'] == expected
    assert values['incompatible_types'] == '1'
