"""``panto sweep`` and the offline closed loop it runs.

Unit tests check the closed loop against independent formulations (the compiled whole-run
integrator, a hand-written lockstep loop, shifted control histories), the statistics
against numpy, and the SPEC rules. Ray tests (marked ``ray`` and ``slow``) run one small
sweep serially and compare bit for bit: a local Ray instance, a two-node cluster on
loopback addresses in a private network namespace, and a driver SIGKILLed halfway then
resumed. One ROS test checks the closed loop against the PID node in lockstep.
"""

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import textwrap
import time

import numpy as np
import pytest
from helpers import PANTO

from panto_control.controllers.closed_loop import (
    force_statistics,
    run_closed_loop,
    uncontrolled_force,
)
from panto_control.controllers.feedforward import FeedforwardPlayer
from panto_control.controllers.pid import ContactForcePid
from panto_control.controllers.registry import ControllerContext, build_controller
from panto_control.ocp.files import reference_feedforward_file
from panto_control.studies import isolation
from panto_control.studies.cases import expand
from panto_control.studies.results import JOURNAL, Journal, read_table
from panto_control.studies.sweep_spec import SpecError, load_spec, parse_spec
from panto_sim.cli.main import main as panto
from panto_sim.formats.feedforward import FeedforwardFileError, read_feedforward
from panto_sim.model.integrator import Integrator, simulate, support_stages
from panto_sim.model.params import load_parameters

SWEEP = [*PANTO, 'sweep']

#: The Ray tests' sweep: 8 plants (m5 = -7.5 kg is invalid: those cases must fail) x 2.
SMALL_SPEC = """
name: small
run: {dt: 0.001, duration: 3.0}
controllers: [none, pid]
grid:
  f1: [1.45, 1.515, 1.58, 1.65]
  m5: {scale: [1.0, -1.0]}
"""
CASES = 16


def context(dt, duration, control_dt=None):
    return ControllerContext(dt=dt, control_dt=control_dt or dt, duration=duration,
                             steps=int(round(duration / dt)), model=load_parameters())


# ------------------------------------------------------------------------ closed loop
def test_uncontrolled_loop_equals_the_compiled_whole_run():
    params = load_parameters().replace(duration=4.0)
    loop = run_closed_loop(params, build_controller('none', context(0.02, 4.0)),
                           dt=0.02, duration=4.0)
    whole = Integrator(params).run(steps=200)
    assert np.array_equal(loop.force, whole.contact_force)
    assert np.array_equal(loop.z, whole.z)
    assert np.array_equal(loop.force, uncontrolled_force(params, 0.02, 4.0))


def test_feedforward_is_held_on_its_own_grid():
    """At dt = 4 ms the file's 0.02 s values hold for 5 steps each (simulate with repeats)."""
    params = load_parameters().replace(dt=0.004, duration=2.0)
    feedforward = read_feedforward(reference_feedforward_file())
    ctx = context(0.004, 2.0)
    loop = run_closed_loop(params, build_controller('feedforward', ctx), dt=0.004,
                           duration=2.0)
    held = np.repeat(feedforward.u[:100], 5)
    assert np.array_equal(loop.u, held)
    assert np.array_equal(loop.force, simulate(params, u=held).contact_force)
    with pytest.raises(FeedforwardFileError, match='covers'):
        FeedforwardPlayer(feedforward, dt=0.004, steps=5000)      # 20 s from a 10 s file
    with pytest.raises(FeedforwardFileError, match='not a whole number'):
        FeedforwardPlayer(feedforward, dt=0.003, steps=100)


def test_pid_answers_the_force_of_its_own_step_like_the_lockstep_node():
    """A hand-written lockstep loop (simulator + PID node semantics) gives the same bits."""
    params = load_parameters().replace(dt=0.001, duration=1.0)
    loop = run_closed_loop(params, build_controller('pid', context(0.001, 1.0),
                                                    {'kp': 40.0}), dt=0.001, duration=1.0)
    integ, law = Integrator(params), ContactForcePid(kp=40.0, dt=0.001)
    s, sd = support_stages(params, params.dt, params.steps)
    z, forces, commands = integ.z0, [], []
    for k in range(params.steps):
        forces.append(integ.contact_force(z, s[k, 0], sd[k, 0]))
        commands.append(float(np.clip(law.update(forces[-1]), -1000.0, 1000.0)))
        z = integ.step(z, commands[-1], s[k], sd[k], k)
    forces.append(integ.contact_force(z, s[-1, 2], sd[-1, 2]))
    assert np.array_equal(loop.force, forces)
    assert np.array_equal(loop.u, commands)
    assert np.abs(loop.force - uncontrolled_force(params, 0.001, 1.0)).max() > 1.0


def test_actuator_delay_shifts_the_applied_history():
    params = load_parameters().replace(dt=0.02, duration=2.0)
    ctx = context(0.02, 2.0)
    loop = run_closed_loop(params, build_controller('feedforward', ctx), dt=0.02,
                           duration=2.0, delay_steps=3)
    u = read_feedforward(reference_feedforward_file()).u[:100]
    shifted = np.concatenate([np.zeros(3), u[:-3]])
    assert np.array_equal(loop.u, shifted)
    assert np.array_equal(loop.force, simulate(params, u=shifted).contact_force)


def test_noise_reaches_only_the_measurement_and_is_seeded():
    params = load_parameters().replace(dt=0.001, duration=0.5)
    ctx = context(0.001, 0.5)
    runs = [run_closed_loop(params, build_controller('pid', ctx), dt=0.001, duration=0.5,
                            noise_std=2.0, seed=seed) for seed in (7, 7, 8)]
    assert np.array_equal(runs[0].force, runs[1].force)
    assert not np.array_equal(runs[0].force, runs[2].force)
    clean = run_closed_loop(params, build_controller('pid', ctx), dt=0.001, duration=0.5)
    assert runs[0].force[0] == clean.force[0]                 # F_0 is before any command
    assert not np.array_equal(runs[0].force[1:], clean.force[1:])


@pytest.mark.slow
def test_optimal_feedforward_per_operating_point_beats_the_nominal_file():
    """At f1 x 1.05 the nominal file is worse than no control; the optimum for the
    case's own plant (knowledge: plant) is not, and with knowledge: model it is the file."""
    nominal = load_parameters()
    plant = nominal.replace(f1=1.05 * nominal.f1)
    ctx = ControllerContext(dt=0.02, control_dt=0.02, duration=10.0, steps=500,
                            model=nominal, plant=plant)
    baseline = uncontrolled_force(plant, 0.02, 10.0)

    def reduction(name, **settings):
        loop = run_closed_loop(plant, build_controller(name, ctx, settings), dt=0.02,
                               duration=10.0)
        return force_statistics(loop.force, baseline)['reduction_pct']

    shipped = reduction('feedforward')
    assert shipped < 0.0
    assert reduction('optimal_feedforward', knowledge='plant') > 90.0
    assert reduction('optimal_feedforward', knowledge='model') == pytest.approx(shipped,
                                                                                abs=2.0)


def test_force_statistics_against_numpy():
    rng = np.random.default_rng(3)
    baseline = -30.0 + 15.0 * rng.standard_normal(1001)
    force = -29.0 + 3.0 * rng.standard_normal(1001)
    force[[5, 17]] = [0.0, 2.5]               # F > 0 (compression) at one sample only
    stats = force_statistics(force, baseline)
    assert stats['std_F'] == pytest.approx(np.std(force), rel=1e-13)
    assert stats['reduction_pct'] == pytest.approx(
        100 * (1 - np.std(force) / np.std(baseline)), rel=1e-12)
    assert stats['max_abs_dev_F'] == pytest.approx(np.max(np.abs(force - force.mean())),
                                                   rel=1e-14)
    assert stats['compressed_pct'] == pytest.approx(100 * 1 / 1001)
    assert stats['record_samples'] == 1001


# ------------------------------------------------------------------------ SPEC
def write(tmp_path, text, name='spec.yaml'):
    path = os.path.join(tmp_path, name)
    with open(path, 'w', encoding='utf-8') as stream:
        stream.write(textwrap.dedent(text))
    return path


BAD_SPECS = {
    'unknown parameter': ("controllers: [none]\ngrid: {m9: [1.0, 2.0]}\n",
                          "unknown parameter 'm9'"),
    'empty list': ("controllers: [none]\ngrid: {m5: []}\n", 'empty range'),
    'empty linspace': ("controllers: [none]\ngrid: {m5: {linspace: [1.0, 2.0, 0]}}\n",
                       'empty range'),
    'empty uniform': ("controllers: [none]\nmonte_carlo: {count: 3, parameters: "
                      "{k3: {distribution: uniform, low: 2.0, high: 1.0}}}\n", 'empty range'),
    'bad distribution': ("controllers: [none]\nmonte_carlo: {count: 3, parameters: "
                         "{k3: {distribution: lognormal, relative: 0.1}}}\n",
                         "unknown distribution 'lognormal'"),
    'distribution fields': ("controllers: [none]\nmonte_carlo: {count: 3, parameters: "
                            "{k3: {distribution: normal, low: 1.0}}}\n", 'takes mean and std'),
    'unknown controller': ("controllers: [none, lqr]\n", "unknown controller 'lqr'"),
    'unknown setting': ("controllers: [{name: pid, kq: 1.0}]\n", 'unknown setting(s) kq'),
    'bad choice': ("controllers: [{name: optimal_feedforward, knowledge: oracle}]\n",
                   'must be one of model, plant'),
    'bad grid': ("controllers: [none]\nrun: {dt: 0.003, duration: 1.0}\n", 'whole number'),
    'feedforward grid': ("controllers: [feedforward]\nrun: {dt: 0.003, duration: 3.0}\n",
                         'control_dt = 0.02 s is not a whole number of simulation steps'),
    'feedforward horizon': ("controllers: [feedforward]\nrun: {dt: 0.002, duration: 12.0}\n",
                            'feedforward covers 10 s'),
}


@pytest.mark.parametrize('case', sorted(BAD_SPECS))
def test_a_bad_spec_is_refused_with_one_line_before_anything_runs(tmp_path, capsys, case):
    text, expected = BAD_SPECS[case]
    out = os.path.join(tmp_path, 'out')
    code = panto(['sweep', write(tmp_path, text), '--out', out, '--serial'])
    captured = capsys.readouterr()
    assert code == 2
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('panto sweep: error: SPEC '), captured.err
    assert expected in lines[0]
    assert not os.path.exists(out) and captured.out == ''


def test_monte_carlo_samples_depend_only_on_seed_and_index(tmp_path):
    text = """
    controllers: [none, feedforward]
    grid: {f1: [1.5, 1.6]}
    monte_carlo:
      seed: 5
      count: {count}
      parameters:
        m5: {distribution: uniform, relative: 0.2}
        k3: {distribution: normal, mean: 10000.0, std: 500.0}
    """
    small = load_spec(write(tmp_path, text.replace('{count}', '4'), 'a.yaml'))
    large = load_spec(write(tmp_path, text.replace('{count}', '9'), 'b.yaml'))
    assert [small.sample(i) for i in range(4)] == [large.sample(i) for i in range(4)]
    m5 = [large.sample(i)['m5'] for i in range(9)]
    assert all(6.0 <= v <= 9.0 for v in m5) and len(set(m5)) == 9
    cases = expand(small)
    assert len(cases) == 2 * 4 * 2
    assert [c.case_id for c in cases] == [c.case_id for c in expand(small)]   # stable
    assert len({c.case_id for c in cases}) == len(cases)
    # the plant of a case id is the same for both controllers, and the noise seed with it
    assert cases[0].plant_id == cases[1].plant_id != cases[2].plant_id


def test_case_hash_follows_the_contents_of_files(tmp_path):
    feedforward = read_feedforward(reference_feedforward_file())
    path = os.path.join(tmp_path, 'ff.csv')
    feedforward.write(path)
    spec_text = "controllers: [{name: feedforward, file: ff.csv}]\n"
    first = expand(load_spec(write(tmp_path, spec_text)))[0].case_id
    feedforward.u[10] += 1.0
    feedforward.write(path)
    assert expand(load_spec(write(tmp_path, spec_text)))[0].case_id != first
    with pytest.raises(SpecError, match='does not exist'):
        parse_spec({'controllers': [{'name': 'feedforward', 'file': 'nope.csv'}]},
                   os.path.join(tmp_path, 's.yaml'))


def test_journal_ignores_a_torn_last_line(tmp_path):
    journal = Journal(str(tmp_path))
    journal.append({'case_id': 'a', 'status': 'ok', 'stats': {}})
    journal.close()
    with open(os.path.join(tmp_path, JOURNAL), 'a', encoding='utf-8') as stream:
        stream.write('{"case_id": "b", "sta')                  # a kill mid-write
    assert set(Journal(str(tmp_path)).finished()) == {'a'}
    journal = Journal(str(tmp_path))
    journal.append({'case_id': 'c', 'status': 'failed', 'stats': {}})
    journal.close()
    assert set(Journal(str(tmp_path)).finished()) == {'a', 'c'}


# ------------------------------------------------------------------------ sweeps (Ray)
@pytest.fixture
def ray_env(ros_env):
    """Environment of a sweep child: Ray's session files in a private directory."""
    scratch = tempfile.mkdtemp(prefix='panto_ray_')    # short: Ray's socket paths
    yield dict(ros_env, RAY_TMPDIR=scratch)
    shutil.rmtree(scratch, ignore_errors=True)


@pytest.fixture(scope='module')
def small_spec(tmp_path_factory):
    return write(tmp_path_factory.mktemp('spec'), SMALL_SPEC, 'small.yaml')


@pytest.fixture(scope='module')
def serial_table(small_spec, tmp_path_factory):
    """The reference: the same sweep serially in this process."""
    out = str(tmp_path_factory.mktemp('serial'))
    assert panto(['sweep', small_spec, '--out', out, '--serial', '--no-plots']) == 0
    return out


def same_bits(a, b):
    """Equal tables bit for bit (float columns compared as their 64-bit patterns)."""
    if a.keys() != b.keys():
        return False
    for name in a:
        if a[name] and isinstance(a[name][0], float):
            if not np.array_equal(np.array(a[name], dtype=float).view(np.uint64),
                                  np.array(b[name], dtype=float).view(np.uint64)):
                return False
        elif a[name] != b[name]:
            return False
    return True


def assert_same_table(out, reference):
    for name in ('results.parquet', 'results.csv'):
        assert same_bits(read_table(os.path.join(out, name)),
                         read_table(os.path.join(reference, name))), name
    with open(os.path.join(out, 'results.csv'), 'rb') as a, \
            open(os.path.join(reference, 'results.csv'), 'rb') as b:
        assert a.read() == b.read()


def journal_records(out):
    with open(os.path.join(out, JOURNAL), encoding='utf-8') as stream:
        return [json.loads(line) for line in stream if line.endswith('\n')]


def our_listeners(pgid):
    """Listening TCP sockets of processes in group ``pgid`` visible in this namespace."""
    text = subprocess.run(['ss', '-tlnpH'], capture_output=True, text=True).stdout
    found = []
    for line in text.splitlines():
        for pid in re.findall(r'pid=(\d+)', line):
            try:
                if os.getpgid(int(pid)) == pgid:
                    found.append(line)
            except ProcessLookupError:
                pass
    return found


@pytest.mark.ray
@pytest.mark.slow
def test_local_ray_sweep_equals_the_serial_loop_and_records_failures(
        small_spec, serial_table, tmp_path, spawn, ray_env):
    if isolation.unshare_command() is None:
        pytest.skip('no network namespace can be created here')
    out = str(tmp_path / 'ray')
    proc = spawn(SWEEP + [small_spec, '--out', out, '--workers', '2', '--no-plots'],
                 env=ray_env)
    listeners = []
    while proc.poll() is None:                    # Ray's servers: none visible out here
        listeners += our_listeners(proc.pid)
        time.sleep(0.5)
    stdout, stderr = proc.communicate()
    assert proc.returncode == 0, stderr
    assert listeners == [] and 'warning' not in stderr, (listeners, stderr)
    assert_same_table(out, serial_table)
    table = read_table(os.path.join(out, 'results.parquet'))
    assert len(table['case_id']) == CASES
    failed = [i for i, s in enumerate(table['status']) if s != 'ok']
    assert [table['m5'][i] for i in failed] == [-7.5] * (CASES // 2)   # the others finished
    assert all("'m5' = -7.5 kg: must be > 0" in table['error'][i] for i in failed)
    assert all(np.isfinite(table['std_F'][i]) for i in range(CASES) if i not in failed)
    nodes = {r['worker'].split(':')[0] for r in journal_records(out)}
    assert nodes == {isolation.NODE_ADDRESS}        # Ray workers ran them, on the loopback


CLUSTER_SCRIPT = """
import json, subprocess, sys
from panto_control.studies import isolation
isolation.loopback_up()
assert isolation.interfaces() == ['lo'], isolation.interfaces()
spec, out, logs = sys.argv[1:4]
with isolation.loopback_cluster(int(sys.argv[4]), log_dir=logs) as (address, env):
    listen = subprocess.run(['ss', '-tlnH'], capture_output=True, text=True).stdout
    run = subprocess.run([sys.executable, '-m', 'panto_sim.cli.main', 'sweep', spec, '--out',
                          out, '--address', address, '--no-plots', '--no-progress'],
                         env=env, capture_output=True, text=True, timeout=600)
print(json.dumps({'code': run.returncode, 'stdout': run.stdout, 'stderr': run.stderr,
                  'listen': listen}))
"""


@pytest.mark.ray
@pytest.mark.slow
def test_two_node_loopback_cluster_gives_the_identical_table(small_spec, serial_table,
                                                             tmp_path):
    command = isolation.isolated_command([sys.executable, '-c', CLUSTER_SCRIPT, small_spec,
                                          str(tmp_path / 'cluster'), str(tmp_path), '6392'])
    if command is None:
        pytest.skip('no network namespace can be created here')
    run = subprocess.run(command, capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, run.stderr[-3000:]
    report = json.loads(run.stdout.strip().splitlines()[-1])
    assert report['code'] == 0, report['stderr']
    assert 'on the Ray cluster 127.0.0.2:6392' in report['stdout']
    assert ':6392 ' in report['listen']                     # the head's GCS, in there
    assert_same_table(str(tmp_path / 'cluster'), serial_table)
    nodes = {r['worker'].split(':')[0] for r in journal_records(str(tmp_path / 'cluster'))}
    assert nodes == {'127.0.0.2', '127.0.0.3'}             # both nodes ran cases


@pytest.mark.ray
@pytest.mark.slow
def test_resume_after_sigkill_of_the_driver_skips_finished_cases(small_spec, serial_table,
                                                                 tmp_path, spawn, ray_env):
    out = str(tmp_path / 'resume')
    proc = spawn(SWEEP + [small_spec, '--out', out, '--workers', '2', '--no-plots'],
                 env=ray_env)
    journal = os.path.join(out, JOURNAL)
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and proc.poll() is None:
        if os.path.isfile(journal) and len(journal_records(out)) >= CASES // 4:
            break
        time.sleep(0.05)
    assert proc.poll() is None, 'the sweep ended before it could be killed'
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    done = {r['case_id'] for r in journal_records(out)}
    assert CASES // 4 <= len(done) < CASES
    assert not os.path.exists(os.path.join(out, 'results.parquet'))   # killed before it
    rerun = subprocess.run(SWEEP + [small_spec, '--out', out, '--workers', '2',
                                    '--no-plots'], capture_output=True, text=True,
                           timeout=600, env=ray_env)
    assert rerun.returncode == 0, rerun.stderr
    assert f'{CASES - len(done)} cases run now, {len(done)} already finished' in rerun.stdout
    records = journal_records(out)
    assert len(records) == CASES and len({r['case_id'] for r in records}) == CASES
    assert_same_table(out, serial_table)


#: Cases long enough (20 s at 1 ms, ~0.8 s each) to be caught running.
LONG_SPEC = """
name: long
run: {dt: 0.001, duration: 20.0}
controllers: [none]
grid:
  f1: [1.45, 1.515, 1.58, 1.65, 1.7, 1.75]
"""


def busy_case_workers(pgid):
    """PIDs of the Ray workers running a case (title and state R) of the raylet of
    process group ``pgid``."""
    procs = {}
    for entry in filter(str.isdigit, os.listdir('/proc')):
        try:
            with open(f'/proc/{entry}/stat', encoding='utf-8') as stream:
                fields = stream.read().rsplit(')', 1)[1].split()
            with open(f'/proc/{entry}/cmdline', 'rb') as stream:
                command = stream.read()
        except OSError:
            continue
        procs[int(entry)] = (fields[0], int(fields[1]), int(fields[2]), command)
    raylets = {pid for pid, (_, _, group, command) in procs.items()
               if group == pgid and b'raylet/raylet' in command}
    return [pid for pid, (state, parent, _, command) in procs.items()
            if parent in raylets and command.startswith(b'ray::_run_case_task') and
            state == 'R']


@pytest.mark.ray
@pytest.mark.slow
def test_a_worker_killed_mid_case_costs_a_rerun_of_that_case_only(tmp_path, spawn, ray_env):
    spec = write(tmp_path, LONG_SPEC, 'long.yaml')
    serial = str(tmp_path / 'serial')
    assert panto(['sweep', spec, '--out', serial, '--serial', '--no-plots']) == 0
    out = str(tmp_path / 'ray')
    proc = spawn(SWEEP + [spec, '--out', out, '--workers', '2', '--no-plots',
                          '--no-progress'], env=ray_env)
    journal = os.path.join(out, JOURNAL)
    killed, before = None, []
    while proc.poll() is None and killed is None:
        before = journal_records(out) if os.path.isfile(journal) else []
        workers = busy_case_workers(proc.pid) if 1 <= len(before) <= 3 else []
        if workers:
            killed = workers[0]
            os.kill(killed, signal.SIGKILL)
        time.sleep(0.01)
    stdout, stderr = proc.communicate(timeout=600)
    assert killed is not None, 'no worker was caught running a case'
    assert proc.returncode == 0, stderr
    assert '6 cases run now, 0 already finished' in stdout
    assert_same_table(out, serial)                   # the killed case ran again, same bits
    records = journal_records(out)
    # every case once, and finished: the killed one by the task's retry on another worker
    # (a case the killed worker had returned just before the signal is journaled with it)
    assert len(records) == 6 and len({r['case_id'] for r in records}) == 6
    assert all(r['status'] == 'ok' and not r['error'] for r in records), records


# ------------------------------------------------------------------------ the PID node
@pytest.mark.slow
def test_closed_loop_equals_the_pid_node_in_lockstep(spawn, tmp_path):
    from hil_helpers import TOPICS, Listener, finish, forces_by_step, node_cmd

    params = load_parameters().replace(dt=0.002, duration=1.0)
    grid = {'dt': params.dt, 'duration': params.duration}
    listener = Listener(TOPICS)
    logs = {name: open(os.path.join(tmp_path, f'{name}.log'), 'w+', encoding='utf-8')
            for name in ('catenary', 'pid', 'simulator')}
    try:
        spawn(node_cmd('panto_sim', 'catenary', use_sim_time=True, **grid),
              stdout=logs['catenary'], stderr=logs['catenary'])
        spawn(node_cmd('panto_control', 'contact_force_pid', dt=params.dt),
              stdout=logs['pid'], stderr=logs['pid'])
        simulator = spawn(node_cmd('panto_sim', 'simulator', wait_for_subscribers=1,
                                   expect_command=True, **grid),
                          stdout=logs['simulator'], stderr=logs['simulator'])
        finish(simulator, logs)
        assert listener.wait_for(
            lambda: len(listener.messages['/pantograph/state']) >= params.steps + 1)
    finally:
        listener.close()
    forces = forces_by_step(listener)
    online = np.array([forces[k] for k in range(params.steps + 1)])
    states = {m.step: m for m in listener.messages['/pantograph/state']}
    ctx = context(params.dt, params.duration)
    loop = run_closed_loop(params, build_controller('pid', ctx), dt=params.dt,
                           duration=params.duration)
    assert np.abs(online - loop.force).max() <= 1e-9
    assert np.array_equal(online, loop.force)                  # in fact bit for bit
    assert np.array_equal([states[k].u for k in range(params.steps)], loop.u)


# ------------------------------------------------------------------------ the elastic line
@pytest.mark.slow
def test_a_sweep_on_the_elastic_line_runs_the_coupled_closed_loop(tmp_path, capsys):
    """``catenary: elastic:FILE``: each case is the elastic closed loop of its controller
    (the uncontrolled one is the catenary's own coupled run; the MPC the elastic MPC), the
    statistics on the contact points of the middle spans; the line enters the case hash."""
    import yaml
    from helpers import write_short_line

    from panto_control.controllers.elastic_loop import elastic_mpc, run_elastic_closed_loop
    from panto_control.mpc.config import load_config
    from panto_sim.catenary.description import load_catenary
    from panto_sim.catenary.line import ElasticLine
    from panto_sim.catenary.loop import run_coupled

    write_short_line(tmp_path)
    text = ('catenary: elastic:short.yaml\nrun: {duration: 0.2}\n'
            'controllers: [none, mpc]\ngrid: {m5: [7.5, 9.0]}\n')
    spec_path = write(tmp_path, text)
    out = os.path.join(tmp_path, 'out')
    assert panto(['sweep', spec_path, '--out', out, '--serial', '--no-plots']) == 0
    assert 'on the elastic line elastic:' in capsys.readouterr().out
    table = read_table(os.path.join(out, 'results.csv'))
    assert table['status'] == ['ok'] * 4 and table['record_dt'] == [0.001] * 4
    line = load_catenary(os.path.join(tmp_path, 'short.yaml'))
    dt, duration = 0.001, 0.2
    for i, m5 in enumerate((7.5, 9.0)):
        plant = load_parameters(None, dt=dt, duration=duration).replace(m5=m5)
        free = run_coupled(plant, ElasticLine(line, dt)).trajectory.contact_force
        assert table['std_F'][2 * i] == free.std() and table['reduction_pct'][2 * i] == 0.0
        mpc = elastic_mpc(load_parameters(None, dt=dt), load_config(), line, dt, 200)
        run = run_elastic_closed_loop(plant, mpc, ElasticLine(line, dt), duration=duration,
                                      support_sink=mpc.support_sample)
        assert table['std_F'][2 * i + 1] == run.force.std()
        assert table['uncontrolled_std_F'][2 * i + 1] == free.std()
    eq1 = expand(parse_spec({'run': {'duration': 0.2}, 'controllers': ['none']}, spec_path))
    elastic = expand(load_spec(spec_path))
    assert eq1[0].case_id not in {case.case_id for case in elastic}
    for bad, expected in (('controllers: [optimal_feedforward]\n', 'does not run on the '
                           'elastic line'),
                          ('run: {noise_std: 1.0}\ncontrollers: [none]\n', 'run noise_std'),
                          ('run: {duration: 9.0}\ncontrollers: [none]\n', 'beyond x')):
        with pytest.raises(SpecError, match=expected):
            parse_spec(yaml.safe_load('catenary: elastic:short.yaml\n' + bad), spec_path)
