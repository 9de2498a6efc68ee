"""Recordings of the real node set are complete, or say what they miss (multi-process).

Lockstep at 1 kHz with the recorder: every step of every stream topic is in the file (three
60 s runs); a recorder stalled (SIGSTOP) for seconds holds the lockstep plant back and loses
nothing; a recorder without backpressure and with a small keep-last queue loses messages and
reports every lost step, in its log, in the file's metadata and through ``panto resimulate``
(never silently). The file check (``check_run``, from the file's own message indexes) is
independent of the recorder's count. And a run with an external controller that sends NaN,
commands beyond u_max and then stops answering re-simulates from the applied u.
"""

import os
import signal
import subprocess
import time

import pytest
from helpers import PANTO, panto
from hil_helpers import Listener, finish, start_run

from panto_msgs.msg import ActuatorCommand, ContactForce
from panto_sim.hil.orchestrate import executable
from panto_sim.recording.integrity import check_run, gap_report, recorded_summary
from panto_sim.recording.reader import open_run

STREAMS = ('/pantograph/state', '/contact_force', '/catenary/support')


def assert_every_step(path, steps):
    """Every step 0..steps (support 0..steps-1) of each stream topic is in the file."""
    run = open_run(str(path))
    checked = check_run(run)
    for topic in STREAMS:
        entry = checked['topics'][topic]
        last = steps if topic != '/catenary/support' else steps - 1
        assert entry['missing'] == 0 and entry['last_step'] == last, (topic, entry)
        assert run.counts[topic] == last + 1, (topic, run.counts[topic])
    assert recorded_summary(run)['complete'] is True
    assert gap_report(run) == []


@pytest.mark.slow
def test_lockstep_1khz_60s_records_every_step_three_times(ros_env, tmp_path):
    for attempt in range(3):
        result = panto('run', '--dt', 0.001, '--duration', 60, '--record', tmp_path,
                       '--name', f'run{attempt}', env=ros_env)
        assert result.returncode == 0, result.stdout + result.stderr
        assert 'warning' not in result.stderr, result.stderr
        assert_every_step(tmp_path / f'run{attempt}.mcap', 60000)


def recorder(spawn, tmp_path, output, **parameters):
    log = open(tmp_path / 'recorder.log', 'w+', encoding='utf-8')
    cmd = [executable('panto_sim', 'recorder'), '--ros-args', '-p', f'output:={output}']
    for key, value in parameters.items():
        cmd += ['-p', f'{key}:={value}']
    return spawn(cmd, stdout=log, stderr=log), log


def stall(proc, listener, resume_when, after_step=100):
    """SIGSTOP ``proc`` once the run has published step ``after_step`` (seen by ``listener``,
    so the recorder has been receiving), SIGCONT when ``resume_when(steps published during
    the stall)`` holds."""
    def newest():
        forces = listener.messages['/contact_force']
        return forces[-1].step if forces else -1
    assert listener.wait_for(lambda: newest() >= after_step, 120), 'the run did not start'
    os.kill(proc.pid, signal.SIGSTOP)
    stopped_at = newest()
    try:
        listener.wait_for(lambda: resume_when(newest() - stopped_at), 180)
    finally:
        os.kill(proc.pid, signal.SIGCONT)


def held_for(seconds):
    """A stall of ``seconds`` of wall time, whatever the plant publishes meanwhile."""
    end = time.monotonic() + seconds
    return lambda published: time.monotonic() >= end


def stop_recorder(proc, log):
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=60) == 0
    log.seek(0)
    return log.read()


def test_stalled_recorder_holds_the_lockstep_plant_and_loses_nothing(spawn, tmp_path):
    """A 4 s stall (about 5000 steps of this plant, more than the publishers keep)."""
    output = tmp_path / 'stalled.mcap'
    rec, log = recorder(spawn, tmp_path, output)
    simulator, _, logs = start_run(spawn, tmp_path, 0.001, 8.0)
    listener = Listener({'/contact_force': ContactForce})
    try:
        stall(rec, listener, held_for(4.0))
    finally:
        listener.close()
    simulator_log = finish(simulator, logs, timeout=180)
    assert 'acknowledged' not in simulator_log, simulator_log    # nothing lost: no warning
    text = stop_recorder(rec, log)
    assert 'every step recorded' in text, text
    assert_every_step(output, 8000)


def test_recorder_that_loses_messages_reports_every_lost_step(spawn, tmp_path):
    """No backpressure and a keep-last queue of 50: a stall over 1000 published steps
    overwrites messages; the steps missing from the file are exactly the ones reported, by
    the recorder (log and panto_integrity) and by resimulate, which fails."""
    output = tmp_path / 'lossy.mcap'
    rec, log = recorder(spawn, tmp_path, output, queue_depth=50, pace_plant='false')
    simulator, _, logs = start_run(spawn, tmp_path, 0.001, 8.0)
    listener = Listener({'/contact_force': ContactForce})
    try:        # 20 queues' worth of steps published while the recorder takes nothing
        stall(rec, listener, lambda published: published >= 1000)
    finally:
        listener.close()
    finish(simulator, logs, timeout=180)
    text = stop_recorder(rec, log)
    run = open_run(str(output))
    checked = check_run(run)
    missing = {t: checked['topics'][t]['missing'] for t in STREAMS}
    assert sum(missing.values()) > 0, 'the stall lost nothing: the test proves nothing'
    reported = recorded_summary(run)
    assert reported['complete'] is False
    for topic in STREAMS:
        assert reported['topics'][topic]['missing'] == missing[topic], topic
        if missing[topic]:
            assert f'recording incomplete: {topic}: {missing[topic]} of' in text, text
    result = subprocess.run([*PANTO, 'resimulate', str(output)], capture_output=True, text=True,
                            timeout=300)
    assert result.returncode == 1 and 'OK' not in result.stdout, result.stdout
    assert 'missing' in result.stdout and 'misses steps' in result.stderr


def test_resimulate_uses_the_applied_command(spawn, tmp_path):
    """NaN rejected (held), +-5e6 N saturated, then the controller stops answering (held by
    the timeout policy): the recording re-simulates exactly, and the differences between
    sent and applied commands are reported."""
    plan = {5: float('nan'), 6: 5e6, 7: -5e6}

    def answer(listener, msg):
        if msg.step >= 30:                            # the controller "dies"
            return
        command = ActuatorCommand()
        command.header.stamp = msg.header.stamp
        command.step = msg.step
        command.force = plan.get(msg.step, 10.0 + msg.step)
        listener.publishers['/pantograph/command'].publish(command)

    output = tmp_path / 'external.mcap'
    rec, log = recorder(spawn, tmp_path, output, controller='external')
    listener = Listener({'/contact_force': ContactForce}, on_message={'/contact_force': answer},
                        publishers={'/pantograph/command': ActuatorCommand})
    try:        # the recorder has matched the controller's commands before the run starts
        assert listener.wait_for(lambda: listener.publishers['/pantograph/command']
                                 .get_subscription_count() >= 1, 60)
        simulator, _, logs = start_run(spawn, tmp_path, 0.02, 1.0, controller='external',
                                       command_timeout=0.2, u_max=500.0)
        simulator_log = finish(simulator, logs)
        assert 'acknowledged' not in simulator_log, simulator_log  # external peer: no noise
    finally:
        listener.close()
    stop_recorder(rec, log)
    run = open_run(str(output))
    u = {m.step: m.u for m in run.decoded('/pantograph/state')}
    assert u[5] == u[4] and u[6] == 500.0 and u[7] == -500.0 and u[40] == u[29]
    result = subprocess.run([*PANTO, 'resimulate', str(output)], capture_output=True, text=True,
                            timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    assert 'max |dF| = 0.000e+00 N' in result.stdout
    assert 'sent and applied command differ at 3 step(s) (first 5, last 7): 1 non-finite' \
        in result.stdout, result.stdout
    assert '2 beyond the limit' in result.stdout
    assert 'no command sent for 20 step(s) (first 30, last 49)' in result.stdout
