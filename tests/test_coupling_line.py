"""The pantograph coupled to the FE line (panto_sim.catenary): the node set, the CLI, the
sign of the contact force and contact loss, against the offline run and independent truths.
"""

import os

import numpy as np
import pytest
from helpers import REPO, panto, write_short_line

from panto_sim.catenary.description import load_catenary
from panto_sim.catenary.line import ElasticLine
from panto_sim.catenary.loop import run_coupled
from panto_sim.catenary.runs import ELASTIC_DT, assessed_section, elastic_grid, end_of_run_x
from panto_sim.model.params import load_parameters


@pytest.fixture(scope='module')
def short_line(tmp_path_factory):
    """The reference line cut to 4 spans with 0.5 m elements (a quick line, same physics)."""
    path = write_short_line(tmp_path_factory.mktemp('line'))
    assert load_catenary(path).spans == 4
    return path


def test_the_reference_run_ends_at_the_start_of_the_last_span():
    line = load_catenary()
    assert end_of_run_x(line) == 495.0
    dt, duration = elastic_grid(line, None, None)
    assert dt == ELASTIC_DT and duration == pytest.approx(440.0 / 83.333, abs=1e-3)   # 5.28
    assert assessed_section(line) == ((165.0, 385.0), 'spans 3-6')
    with pytest.raises(ValueError, match='beyond x = 495 m'):
        elastic_grid(line, 0.001, 10.0)


def test_a_duration_beyond_the_line_is_refused_with_one_line(tmp_path):
    result = panto('simulate', '--catenary', 'elastic', '--duration', '10', '--out',
                   tmp_path / 'run.csv')
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('panto simulate: error: duration 10 s')
    result = panto('simulate', '--contact', 'unilateral', '--out', tmp_path / 'run.csv')
    assert result.returncode == 2 and 'needs --catenary elastic' in result.stderr


@pytest.mark.slow
def test_raising_p1_raises_f_on_the_fe_line(short_line):
    """F > 0 is compression (eq. 88, y up): pressed harder, F rises and the wire lifts."""
    line = load_catenary(short_line)
    means, lifts = [], []
    for p1 in (2823.109, 5545.0):
        params = load_parameters(None, dt=0.002, duration=1.2).replace(p1=p1)
        run = run_coupled(params, ElasticLine(line, 0.002))
        means.append(run.trajectory.contact_force[300:].mean())
        lifts.append(run.steady_arm_uplift[300:].max())
    assert means[0] < 0 < means[1]
    assert lifts[1] > 0.01 > lifts[0]        # pressing lifts the line by centimetres


@pytest.mark.slow
def test_contact_is_lost_at_small_preload_and_high_speed(short_line):
    line = load_catenary(short_line).replace(speed=110.0)
    params = load_parameters(None, dt=0.002, duration=1.2).replace(p1=3500.0)
    run = run_coupled(params, ElasticLine(line, 0.002), contact_law='unilateral')
    force, contact = run.trajectory.contact_force, run.contact
    losses = int(np.count_nonzero(contact[:-1] & ~contact[1:]))
    assert losses >= 1 and np.all(force[~contact] == 0.0) and np.all(force[contact] > 0.0)
    pressed = run_coupled(params.replace(p1=5545.0), ElasticLine(line, 0.002),
                          contact_law='unilateral')
    assert np.count_nonzero(pressed.contact[:-1] & ~pressed.contact[1:]) < losses


def test_lockstep_node_set_equals_the_offline_run_bit_for_bit(short_line, tmp_path, ros_env):
    duration = 0.2
    result = panto('run', '--catenary', f'elastic:{short_line}', '--params',
                   REPO / 'ros2_ws/src/panto_sim/config/pantograph_pressing.yaml',
                   '--duration', duration, '--record', tmp_path, '--name', 'elastic',
                   env=ros_env)
    assert result.returncode == 0, result.stdout + result.stderr
    from panto_sim.recording.integrity import gap_report
    from panto_sim.recording.reader import open_run

    run_file = open_run(str(tmp_path / 'elastic.mcap'))
    assert gap_report(run_file) == []
    params = load_parameters(str(REPO / 'ros2_ws/src/panto_sim/config/pantograph_pressing.yaml'),
                             dt=ELASTIC_DT, duration=duration)
    offline = run_coupled(params, ElasticLine(load_catenary(short_line), ELASTIC_DT))
    force = run_file.contact_force()
    assert np.array_equal(force['step'], np.arange(params.steps + 1))
    assert np.array_equal(force['force'], offline.trajectory.contact_force)
    state = run_file.series('/pantograph/state', ('theta1', 'x', 's'))
    assert np.array_equal(state['theta1'], offline.trajectory.z[:, 0])
    assert np.array_equal(state['s'], offline.trajectory.s)
    contact = run_file.series('/catenary/contact', ('x_contact', 's_free'))
    assert np.array_equal(contact['x_contact'], offline.x_contact)
    shape = run_file.series('/catenary/shape', ('x_contact',))
    assert len(shape['x_contact']) == int(duration * 20)           # 20 Hz
    assert os.path.getsize(tmp_path / 'elastic.mcap') > 0


@pytest.mark.slow
def test_the_coupled_run_matches_a_monolithic_solve_on_the_fe_line(short_line):
    """The same line and pantograph in one implicit step (trapezoidal pantograph, Newton on
    (z_{k+1}, F_{k+1}), test_coupling.monolithic_run): within 1 % of the F std."""
    from test_coupling import monolithic_run

    line = load_catenary(short_line)
    params = load_parameters(str(REPO / 'ros2_ws/src/panto_sim/config/pantograph_pressing.yaml'),
                             dt=ELASTIC_DT, duration=0.4)
    coupled = run_coupled(params, ElasticLine(line, ELASTIC_DT)).trajectory.contact_force
    monolithic = monolithic_run(params, ElasticLine(line, ELASTIC_DT), params.steps)
    difference = np.abs(coupled - monolithic).max() / coupled.std()
    assert difference < 0.01, difference


@pytest.mark.slow
def test_the_undamped_coupled_run_conserves_energy_on_the_fe_line(short_line):
    """Contact point at rest (no work of the train), no damping anywhere: wire (kinetic +
    strain about the static state) plus pantograph (kinetic, gravity, p1, springs, contact
    spring) is constant to second order in dt; with -F on the wire it is not."""
    from test_coupling import energy_drift

    line = load_catenary(short_line).replace(speed=0.0, rayleigh_alpha=0.0, rayleigh_beta=0.0,
                                             contact_start=82.5)
    make = lambda dt: ElasticLine(line, dt)                     # noqa: E731
    drift = [energy_drift(dt, make, duration=0.5)[0] for dt in (0.002, 0.001)]
    wire_energy = energy_drift(0.001, make, duration=0.5)[1]
    assert drift[1] < 1e-3 * wire_energy                        # 1.4e-4 J of 0.61 J
    assert drift[0] / drift[1] > 2.5                            # second order: 3.1
    reversed_drift, _ = energy_drift(0.001, make, duration=0.5, reverse=True)
    assert reversed_drift > 100 * drift[1]


@pytest.mark.parametrize('compiled', [True, False])
def test_the_next_prediction_map_equals_the_prediction_after_the_step(short_line, compiled):
    """Pipelined realtime coupling: the map sent with p_k, applied to F_{k+1}, is the line's
    own p_{k+1} after advance(F_{k+1}) (dropper set fixed), and the trial steps leave the
    line's states bit for bit as an unpipelined feed's (the kernels and the numpy path)."""
    from panto_sim.catenary.loop import LineFeed

    description = load_catenary(short_line)
    plain = LineFeed(ElasticLine(description, ELASTIC_DT, compiled=compiled))
    feed = LineFeed(ElasticLine(description, ELASTIC_DT, compiled=compiled), pipelined=True)
    forces = np.random.default_rng(7).normal(-30.0, 40.0, 300)
    scale = np.array([1e-2, 1e-1, 1e-2, 1e-1, 1e-4, 1e-1])    # m, m/s, m/N, m/(N s)
    worst = 0.0
    checked = 0
    for force in forces:
        before = feed.current
        slack = feed.line.slack.copy()
        _, after = feed.advance(force)
        _, reference = plain.advance(force)
        assert np.array_equal(after.vector, reference.vector)
        if np.array_equal(slack, feed.line.slack):
            formed = before.next_offset + force * before.next_slope
            worst = max(worst, float(np.max(np.abs(formed - after.vector) / scale)))
            checked += 1
    assert checked > 250
    assert worst <= 1e-12, worst
    # d s_{k+1} / d F_{k+1}, d s_dot_{k+1} / d F_{k+1} are p_k's compliances; c_s, c_s_dot
    # of p_{k+1} do not depend on F_{k+1}
    np.testing.assert_allclose(before.next_slope[:2], before.vector[4:], rtol=1e-9)
    assert np.all(np.abs(before.next_slope[4:]) <= 1e-12 * scale[4:])


class LaggingLine:
    """The catenary node of a realtime run, in process and one step late: on F_k it
    advances the line and sends the map of the next prediction at once, but the line's own
    prediction of step k only with the tick of step k+1 (after the plant needed it)."""

    def __init__(self, line):
        from panto_sim.catenary.loop import LineFeed

        self.feed = LineFeed(line, pipelined=True)
        self.stop_requested, self.plant, self.pending = None, None, []
        self.forces, self.slack_changed = [], []
        self.offset_of = {}                  # step: added to the own prediction's s (a fault)

    def send(self, map_only=False):
        p, dt = self.feed.current, self.plant.dt
        self.plant.on_prediction_map(p.step, dt, p.next_offset, p.next_slope)
        if not map_only:
            self.plant.on_prediction(p.step, dt, p.vector)

    def publish_clock(self, k):
        if k == 0 and self.feed.step == 0:
            self.send()
        for p in [p for p in self.pending if p.step < k]:
            self.pending.remove(p)
            vector = p.vector + np.eye(6)[0] * self.offset_of.get(p.step, 0.0)
            self.plant.on_prediction(p.step, self.plant.dt, vector)

    def publish_force(self, k, force):
        self.forces.append(force)
        if k == self.feed.step + 1:
            slack = self.feed.line.slack.copy()
            self.feed.advance(force)
            self.slack_changed.append(not np.array_equal(slack, self.feed.line.slack))
            self.send(map_only=True)
            self.pending.append(self.feed.current)

    def spin_once(self, timeout):
        pass

    def input_publishers(self, what):
        return ['/catenary'] if what == 'contact' else []

    def interface_problems(self, refresh):
        return []

    def state_subscribers(self):
        return 0

    def recorders_ready(self):
        return True

    def hold(self, k):
        pass

    def log(self, level, text):
        pass

    def publish_state(self, *args):
        pass

    def publish_diagnostics(self, *args):
        pass

    def publish_run_info(self, info):
        pass


def test_a_realtime_run_forms_each_prediction_from_the_map_of_the_step_before(short_line):
    """The ROS-free plant in realtime against a catenary one step late: every prediction of
    steps 1..N is formed from the map sent one step before (none waited for), and the run
    equals the lockstep (offline) run while the dropper set stays fixed (on the short line
    in its first 0.1 s; 0.5 s would see 16 changes and F off by up to 0.2 N)."""
    from panto_sim.hil.plant import Plant
    from panto_sim.hil.settings import PlantSettings

    params = load_parameters(str(REPO / 'ros2_ws/src/panto_sim/config/pantograph_pressing.yaml'),
                             dt=ELASTIC_DT, duration=0.1)
    description = load_catenary(short_line)
    io = LaggingLine(ElasticLine(description, ELASTIC_DT))
    io.offset_of[40] = 1e-7                      # m: the own p_40 disagrees with the map
    settings = PlantSettings(mode='realtime', catenary=f'elastic:{short_line}',
                             real_time_factor=1000.0, startup_timeout=1.0)
    plant = io.plant = Plant(params, settings, io, discovery_settle=0.0)
    assert plant.run() == 0
    offline = run_coupled(params, ElasticLine(description, ELASTIC_DT))
    stats = plant.stats
    assert stats.predictions_pipelined == params.steps and stats.predictions_waited == 0
    assert not any(io.slack_changed)            # no dropper goes slack or taut in 0.1 s
    force = np.array(io.forces)
    assert force.size == params.steps + 1
    scale = np.abs(offline.trajectory.contact_force).max()
    np.testing.assert_allclose(force, offline.trajectory.contact_force, rtol=0,
                               atol=1e-9 * scale)         # 3e-11 N of 105 N
    # the plant compares each formed prediction with the line's own when that comes late
    assert stats.predictions_inexact == 1
    assert 'pipelined 100 waited 0 inexact 1' in plant.input_report()


def test_roll_forward_is_exact_for_a_contact_point_at_constant_velocity():
    """roll_forward's s, s_dot at t_{i+1} are the line's (s_free + c F); beyond, the
    prediction it forms is the exact continuation of a contact point moving at constant
    velocity (s = s0 + v0 t) with the force and the compliances held."""
    from panto_sim.hil.plant import roll_forward

    dt, s0, v0, c_s, c_sd, force = 1e-3, 0.012, -0.3, -2.5e-4, -0.11, 35.0
    p = np.array([s0, v0, s0 + v0 * dt - c_s * force, v0 - c_sd * force, c_s, c_sd])
    for i in range(1, 20):
        p = roll_forward(p, force, dt)
        np.testing.assert_allclose(p, [s0 + v0 * i * dt, v0, s0 + v0 * (i + 1) * dt - c_s * force,
                                       v0 - c_sd * force, c_s, c_sd], rtol=1e-12, atol=1e-15)


class StallingLine(LaggingLine):
    """The lagging catenary with a stall: the answers (map and prediction) to the forces of
    steps ``stall`` are delivered ``lag`` steps late, in order."""

    def __init__(self, line, stall, lag):
        super().__init__(line)
        self.stall, self.lag, self.held = stall, lag, []

    def publish_force(self, k, force):
        for release, p in [item for item in self.held if item[0] <= k]:
            self.held.remove((release, p))
            self.plant.on_prediction_map(p.step, self.plant.dt, p.next_offset, p.next_slope)
            self.plant.on_prediction(p.step, self.plant.dt, p.vector)
        if k in self.stall and k == self.feed.step + 1:
            self.forces.append(force)
            self.feed.advance(force)
            self.held.append((k + self.lag, self.feed.current))
            return
        super().publish_force(k, force)

    def publish_clock(self, k):
        if not self.held:
            super().publish_clock(k)


def stalled_run(short_line, monkeypatch=None, hold=False):
    """(plant, F sent, offline F) of the pressing set on the short line, 0.1 s, realtime,
    against a catenary whose answers to the forces of steps 40-47 come 4 steps late."""
    from panto_sim.hil import plant as plant_module
    from panto_sim.hil.settings import PlantSettings

    params = load_parameters(str(REPO / 'ros2_ws/src/panto_sim/config/pantograph_pressing.yaml'),
                             dt=ELASTIC_DT, duration=0.1)
    description = load_catenary(short_line)
    io = StallingLine(ElasticLine(description, ELASTIC_DT), range(40, 48), 4)
    if hold:                  # the naive alternative: the newest exact prediction held
        monkeypatch.setattr(plant_module, 'roll_forward', lambda p, force, dt: p)
    settings = PlantSettings(mode='realtime', catenary=f'elastic:{short_line}',
                             real_time_factor=1000.0, startup_timeout=1.0)
    plant = io.plant = plant_module.Plant(params, settings, io, discovery_settle=0.0)
    assert plant.run() == 0
    offline = run_coupled(params, ElasticLine(description, ELASTIC_DT))
    return plant, np.array(io.forces), offline.trajectory.contact_force


def test_a_realtime_run_rolls_late_predictions_forward_and_keeps_its_pace(short_line,
                                                                         monkeypatch):
    """Realtime, a catenary stalled for 8 steps (its answers 4 steps late): the plant does not
    wait; the late predictions are rolled forward from the newest exact one with the forces
    it sent, each counted and compared with the line's own when that comes. F stays closer
    to the offline run than with the newest prediction held (pressing set, short line:
    max |F - offline| 5.9 N rolled forward, 6.7 N held)."""
    from panto_sim.hil.plant import ROLL_FORWARD_LIMIT

    plant, force, offline = stalled_run(short_line)
    stats = plant.stats
    assert stats.predictions_waited == 0
    assert 8 <= stats.predictions_extrapolated <= 8 + 4 and stats.max_extrapolation <= 5
    assert stats.predictions_pipelined + stats.predictions_extrapolated == 100
    assert 0.0 < stats.max_extrapolation_error < 1e-3          # m
    assert f'extrapolated {stats.predictions_extrapolated}' in plant.input_report()
    before = slice(0, 41)                                      # F_0 .. F_40: before the stall
    np.testing.assert_allclose(force[before], offline[before], rtol=0, atol=1e-9 * 105.0)
    error = np.abs(force - offline).max()
    held, held_force, _ = stalled_run(short_line, monkeypatch, hold=True)
    held_error = np.abs(held_force - offline).max()
    print(f'max |F - offline|: rolled forward {error:.3f} N, held {held_error:.3f} N; '
          f'|s - the line\'s s| <= {stats.max_extrapolation_error * 1e3:.4f} mm')
    assert error < held_error
    # beyond ROLL_FORWARD_LIMIT ahead of the newest exact prediction the step waits instead
    limit = round(ROLL_FORWARD_LIMIT / ELASTIC_DT)
    plant._newest, plant._newest_map = (50, np.ones(6)), (-1, None)
    assert plant.extrapolated_prediction(50 + limit) is not None
    assert plant.extrapolated_prediction(50 + limit + 1) is None


def test_the_realtime_node_set_forms_predictions_from_the_catenarys_maps(short_line, tmp_path,
                                                                         ros_env):
    """Realtime on the FE line: the catenary sends the map of each next prediction on
    /catenary/contact_map; the plant's s_k is the map of step k-1 applied to F_k wherever
    it used it (counted in the final diagnostics), else the line's own s_k or a rolled-forward
    one (counted); and each map,
    applied to the recorded F_k, is the line's own prediction of step k to 1e-9 wherever
    the dropper set did not change within the step (an offline replay of the forces)."""
    from test_interface import final_diagnostics

    from panto_sim.catenary.loop import LineFeed
    from panto_sim.recording.reader import open_run

    config = REPO / 'ros2_ws/src/panto_sim/config/pantograph_pressing.yaml'
    result = panto('run', '--catenary', f'elastic:{short_line}', '--params', config,
                   '--mode', 'realtime', '--duration', 0.3, '--record', tmp_path,
                   '--name', 'realtime', env=ros_env)
    assert result.returncode == 0, result.stdout + result.stderr
    run_file = open_run(str(tmp_path / 'realtime.mcap'))
    dt, steps = ELASTIC_DT, 300
    force = run_file.contact_force()
    assert np.array_equal(force['step'], np.arange(steps + 1))
    F = force['force']
    state = run_file.series('/pantograph/state', ('s', 's_dot'))
    fields = ('s', 's_dot', 's_free', 's_dot_free', 'compliance', 'compliance_rate')
    own = run_file.series('/catenary/contact', fields)
    own = {k: np.array([own[f][i] for f in fields]) for i, k in enumerate(own['step'])}
    maps = {}
    for _, msg in run_file.decoded_with_time('/catenary/contact_map'):
        step = round((msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec) / dt)
        maps[step] = np.array(msg.offset), np.array(msg.slope)
    assert len(maps) >= steps - 1
    # the plant's s_k: formed from the map of step k-1, the line's own, or (the catenary
    # late on a busy machine) rolled forward, as many as the diagnostics count
    formed, neither = 0, 0
    for k in range(1, steps + 1):
        s = state['s'][k], state['s_dot'][k]
        from_map = maps[k - 1][0][:2] + F[k] * maps[k - 1][1][:2] if k - 1 in maps else None
        if from_map is not None and s == tuple(from_map):
            formed += 1
        elif s != tuple(own[k][:2]):
            neither += 1
    _, values = final_diagnostics(str(tmp_path / 'realtime.mcap'))
    pipelined = int(values['predictions_pipelined'])
    assert 0 < pipelined <= formed
    assert neither <= int(values['predictions_extrapolated'])
    # the maps against the line's own predictions: the recorded forces replayed offline
    feed = LineFeed(ElasticLine(load_catenary(short_line), dt))
    scale = np.array([1e-2, 1e-1, 1e-2, 1e-1, 1e-4, 1e-1])    # m, m/s, m/N, m/(N s)
    checked = 0
    for k in range(1, steps + 1):
        slack = feed.line.slack.copy()
        _, replayed = feed.advance(F[k])
        assert np.array_equal(replayed.vector, own[k]), k
        if k - 1 in maps and np.array_equal(slack, feed.line.slack):
            offset, slope = maps[k - 1]
            assert np.all(np.abs(offset + F[k] * slope - own[k]) <= 1e-9 * scale), k
            checked += 1
    assert checked >= 250


def test_array_backed_float64_fields_serialize_like_lists():
    """The catenary node fills float64[] fields from numpy as array.array: the message reads
    back with the values, as one filled from lists does."""
    from rclpy.serialization import deserialize_message, serialize_message

    from panto_msgs.msg import CatenaryShape
    from panto_sim.ros.fields import float64_sequence

    values = np.random.default_rng(5).standard_normal((3, 661))
    values[0, 0] = np.inf
    by_array, by_list = CatenaryShape(), CatenaryShape()
    for name, row in zip(('x', 'contact_wire', 'messenger_wire'), values):
        setattr(by_array, name, float64_sequence(row))
        setattr(by_list, name, row.tolist())
    for message in (by_array, by_list):   # (the CDR padding bytes are not defined)
        back = deserialize_message(serialize_message(message), CatenaryShape)
        for name, row in zip(('x', 'contact_wire', 'messenger_wire'), values):
            assert np.array_equal(np.array(getattr(back, name)), row), name
    assert float64_sequence(np.arange(3, dtype=np.int64)).tolist() == [0.0, 1.0, 2.0]


#: In a fresh process: a pipelined feed on the line sys.argv[1], warmed up, then steps with an
#: uplift force that slackens droppers; prints the compiled kernels' signature counts after
#: the warm-up and after the steps, and the most droppers slack at once.
FIRST_CALLS = r'''
import json, sys
import numba
from panto_sim.catenary import coupling, kernels
from panto_sim.catenary.description import load_catenary
from panto_sim.catenary.line import ElasticLine
from panto_sim.catenary.loop import LineFeed

def signatures():
    return {f'{m.__name__}.{n}': len(d.signatures) for m in (kernels, coupling)
            for n, d in vars(m).items() if isinstance(d, numba.core.dispatcher.Dispatcher)}

feed = LineFeed(ElasticLine(load_catenary(sys.argv[1]), 1e-3), 20, pipelined=True)
feed.warm_up()
warm, slack = signatures(), 0
for k in range(400):
    feed.advance(10.0 * min(k + 1, 250))          # ramp to 2.5 kN, pressing the wire up
    if feed.shape_due():
        feed.shape()
    slack = max(slack, int(feed.line.slack.sum()))
print(json.dumps({'warm': warm, 'after': signatures(), 'slack': slack}))
'''


def test_the_warm_up_loads_every_kernel_the_steps_call(short_line):
    """A kernel's first call loads it from numba's cache (3-15 ms: a realtime step missed):
    after LineFeed.warm_up no step, slack droppers included, calls a kernel for the first
    time. Counted by numba's own record of each kernel's compiled signatures."""
    import json
    import subprocess
    import sys

    out = subprocess.run([sys.executable, '-c', FIRST_CALLS, short_line], check=True,
                         capture_output=True, text=True, timeout=600).stdout
    found = json.loads(out)
    assert found['slack'] >= 3                               # the slack-set path ran
    assert found['after'] == found['warm']
    assert sum(found['warm'].values()) >= 5                 # the kernels were seen
