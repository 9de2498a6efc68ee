"""The ROS-free HIL layer: step buffers, command gate, tick follower and the plant loop.

The plant loop runs here against an in-process transport double (no ROS): its lockstep run
must equal the offline integrator bit for bit, and each input policy must do what the
simulator node documents.
"""

import math

import numpy as np
import pytest

from panto_sim.hil.commands import LIMIT_REJECT, CommandGate
from panto_sim.hil.inputs import StepBuffer
from panto_sim.hil.plant import ERROR, OK, WARN, Plant, RunStopped
from panto_sim.hil.settings import PLANT_SETTINGS, PlantSettings
from panto_sim.hil.steps import TickFollower, stamp_of_step, step_of_stamp
from panto_sim.model.integrator import simulate
from panto_sim.model.params import PantographParameters, load_parameters
from panto_sim.model.reference import support_motion


# ------------------------------------------------------------------------ buffers and gates
def test_stamps_and_steps_round_trip_on_the_grid():
    for dt in (0.02, 0.001, 0.0005):
        for k in (0, 1, 7, 999, 10_000, 123_456):
            sec, nsec = stamp_of_step(k, dt)
            assert 0 <= nsec < 1_000_000_000
            assert step_of_stamp(sec * 1_000_000_000 + nsec, dt) == k


def test_step_buffer_takes_by_step_and_counts_stale_inputs():
    buffer = StepBuffer()
    assert buffer.put(3, 'c') and buffer.put(1, 'a') and buffer.put(2, 'b')
    assert buffer.take(2) == 'b'
    assert not buffer.has(1)                   # older steps are dropped by take
    assert not buffer.put(2, 'late') and buffer.stale == 1
    assert buffer.latest_at_or_before(5) == (3, 'c')
    assert buffer.take(4) is None and buffer.consumed_upto == 4
    assert buffer.received == 4


def test_step_buffer_is_bounded():
    buffer = StepBuffer(capacity=10)
    for k in range(100):
        buffer.put(k, k)
    assert len(buffer.items) == 10 and min(buffer.items) == 90


def test_command_gate_saturates_or_rejects():
    gate = CommandGate(u_max=100.0)
    assert gate.filter(50.0) == (50.0, '')
    assert gate.filter(1e300) == (100.0, '') and gate.filter(-500.0) == (-100.0, '')
    assert gate.filter(math.nan)[0] is None and gate.filter(math.inf)[0] is None
    assert (gate.saturated, gate.rejected_nonfinite) == (2, 2)
    strict = CommandGate(u_max=100.0, limit_policy=LIMIT_REJECT)
    value, reason = strict.filter(-101.0)
    assert value is None and 'u_max' in reason and strict.rejected_limit == 1


def test_tick_follower_publishes_each_step_once_and_follows_a_restart():
    dt = 0.01
    follower = TickFollower(dt, steps=20, lookahead=3)
    def ns(k):
        return sum(x * y for x, y in zip(stamp_of_step(k, dt), (1_000_000_000, 1)))
    assert list(follower.steps_for_tick(ns(0))) == [0, 1, 2, 3]
    assert list(follower.steps_for_tick(ns(0))) == []            # a repeated tick
    assert list(follower.steps_for_tick(ns(2))) == [4, 5]
    assert list(follower.steps_for_tick(ns(18))) == list(range(6, 20))   # capped at N - 1
    assert list(follower.steps_for_tick(ns(0))) == [0, 1, 2, 3]  # the clock restarted
    assert follower.published == 4 + 2 + 14 + 4


# ------------------------------------------------------------------------ the plant loop
class FakeIO:
    """The simulator node's transport, in process: a catenary answers each clock tick and
    an optional controller answers each contact force (as the lockstep peers do)."""

    def __init__(self, params, law=None, support=True):
        self.params, self.law, self.support = params, law, support
        self.stop_requested = None
        self.plant = None
        self.clock, self.forces, self.states, self.logs, self.diagnostics = [], [], [], [], []
        self.spins = 0
        self.command_hook = None             # called instead of the law when set
        self.uplift_publisher = False
        self.on_spin = None                  # called at every spin (late inputs arrive)
        self.problems = []                   # what the graph check reports
        self.refreshes = []                  # (step, refresh) of every graph check

    def sample(self, k):
        dt = self.params.dt
        t = k * dt + np.array([0.0, 0.5 * dt, dt])
        s, s_dot, _ = support_motion(self.params, t)
        return s, s_dot

    def spin_once(self, timeout):
        self.spins += 1
        if self.on_spin is not None:
            self.on_spin()

    def publish_clock(self, k):
        self.clock.append(k)
        if self.support and k < self.params.steps:
            s, s_dot = self.sample(k)
            self.plant.on_support(k, self.params.dt, s[0], s_dot[0], 0.0, s[1], s_dot[1],
                                  s[2], s_dot[2])

    def publish_force(self, k, force):
        self.forces.append((k, force))
        if self.command_hook is not None:
            self.command_hook(k, force)
        elif self.law is not None and k < self.params.steps:
            self.plant.on_command(k, self.law(k, force))

    def publish_state(self, k, z, force, s, s_dot, u, violation):
        self.states.append((k, z.copy(), u))

    def publish_diagnostics(self, k, level, message, values):
        self.diagnostics.append((k, level, message, dict(values)))

    def publish_run_info(self, info):
        self.run_info = info

    def interface_problems(self, refresh):
        self.refreshes.append((self.plant.k, refresh))
        return list(self.problems)

    def input_publishers(self, what):
        if what == 'uplift':
            return ['/controller'] if self.uplift_publisher else []
        if what == 'command':
            return ['/controller'] if self.law or self.command_hook else []
        return ['/catenary'] if self.support else []

    def state_subscribers(self):
        return 1

    def recorders_ready(self):
        return True

    def hold(self, k):
        self.held = k

    def log(self, level, text):
        self.logs.append((level, text))


def make_plant(params, law=None, support=True, **settings):
    settings.setdefault('startup_timeout', 0.5)
    io = FakeIO(params, law, support)
    plant = Plant(params, PlantSettings(**settings), io, discovery_settle=0.0)
    io.plant = plant
    return plant, io


@pytest.fixture(scope='module')
def params():
    return load_parameters().replace(duration=1.0)


def test_plant_settings_are_the_declared_node_settings():
    defaults = PlantSettings()
    assert {s.name: s.default for s in PLANT_SETTINGS} == vars(defaults)
    with pytest.raises(ValueError, match='timeout_policy'):
        PlantSettings(timeout_policy='retry')


def test_lockstep_uncontrolled_equals_the_offline_integrator(params):
    plant, io = make_plant(params)
    assert plant.run() == 0
    offline = simulate(params)
    assert [k for k, _ in io.forces] == list(range(params.steps + 1))
    assert np.array_equal(np.array([f for _, f in io.forces]), offline.contact_force)
    assert np.array_equal(np.array([z for _, z, _ in io.states]), offline.z)
    assert io.run_info['steps'] == params.steps
    assert plant.stats.support_missed == 0


def test_lockstep_commands_equal_the_offline_controlled_run(params):
    u = 40.0 * np.sin(2 * np.pi * 3.0 * params.dt * np.arange(params.steps))
    plant, io = make_plant(params, law=lambda k, force: u[k], expect_command=True)
    assert plant.run() == 0
    offline = simulate(params, u=u)
    assert np.array_equal(np.array([f for _, f in io.forces]), offline.contact_force)
    assert plant.stats.commands_used == params.steps
    assert 'commands used 50 missed 0 rejected 0 saturated 0' in plant.input_report()


def test_commands_beyond_u_max_are_saturated_like_the_offline_run(params):
    u = np.where(np.arange(params.steps) % 7 == 0, 1e300, 20.0)
    plant, io = make_plant(params, law=lambda k, force: u[k], expect_command=True, u_max=500.0)
    assert plant.run() == 0
    offline = simulate(params, u=np.clip(u, -500.0, 500.0))
    assert np.array_equal(np.array([f for _, f in io.forces]), offline.contact_force)
    assert plant.gate.saturated == int(np.count_nonzero(u > 500.0))
    assert max(abs(applied) for _, _, applied in io.states) == 500.0


@pytest.mark.parametrize('policy', ['hold', 'zero'])
def test_a_silent_controller_costs_one_timeout_then_the_policy_applies_at_once(params,
                                                                             policy):
    """After the controller stops answering at step 20, u_k is held (or zero) and only the
    first missing step waits its timeout: the rest apply the policy without waiting."""
    def law(k, force):
        return 10.0 + k if k < 20 else None

    plant, io = make_plant(params, expect_command=True, command_timeout=0.2,
                           timeout_policy=policy)
    io.command_hook = lambda k, force: (law(k, force) is not None
                                        and plant.on_command(k, law(k, force)))
    spins = []
    io.publish_clock = (lambda original: lambda k: (spins.append(io.spins), original(k)))(
        io.publish_clock)
    assert plant.run() == 0
    applied = np.array([u for _, _, u in io.states[:params.steps]])
    expected_tail = 29.0 if policy == 'hold' else 0.0
    assert np.all(applied[:20] == 10.0 + np.arange(20)) and np.all(applied[20:] == expected_tail)
    assert plant.stats.commands_missed == params.steps - 20
    waits = np.diff(spins)                # spins spent per step
    assert waits[20] > 1 and np.all(waits[21:] <= 1)


def test_a_returning_controller_is_waited_for_again(params):
    plant, io = make_plant(params, expect_command=True, command_timeout=0.05)
    io.command_hook = lambda k, force: (k < 10 or k >= 30) and plant.on_command(k, 5.0)
    assert plant.run() == 0
    assert plant.stats.commands_missed == 20
    assert plant.stats.commands_used == params.steps - 20


def test_timeout_policy_stop_ends_the_run_naming_step_and_time(params):
    plant, io = make_plant(params, expect_command=True, command_timeout=0.01,
                           timeout_policy='stop')
    io.command_hook = lambda k, force: k < 5 and plant.on_command(k, 1.0)
    assert plant.run() == 1
    level, text = io.logs[-2]
    assert level == 'error' and 'step 5' in text and 't = 0.100000 s' in text
    assert io.diagnostics[-1][1] == ERROR


def test_non_finite_commands_never_reach_the_integrator(params):
    plant, io = make_plant(params, expect_command=True, command_timeout=5.0)
    io.command_hook = lambda k, force: plant.on_command(k, math.nan if k == 3 else 2.0)
    assert plant.run() == 0
    applied = [u for _, _, u in io.states[:params.steps]]
    assert applied[3] == 2.0 and all(np.isfinite(applied))       # held, no wait
    assert plant.gate.rejected_nonfinite == 1 and plant.stats.commands_missed == 1


def test_no_support_publisher_stops_lockstep_before_the_first_step(params):
    plant, io = make_plant(params, support=False, startup_timeout=0.01)
    with pytest.raises(RunStopped, match='no support publisher'):
        plant.run()
    assert not io.forces


def test_missing_support_first_step_stops_lockstep(params):
    plant, io = make_plant(params, support_timeout=0.01)
    io.publish_clock = io.clock.append            # the catenary is there but silent
    assert plant.run() == 1
    assert 'no support sample for step 0' in io.logs[-2][1]


def test_a_command_in_a_run_without_controller_is_cross_talk(params):
    plant, io = make_plant(params, command_publishers=0, command_timeout=0.1)
    io.command_hook = lambda k, force: k == 10 and plant.on_command(k, 3.0)
    assert plant.run() == 1
    assert 'cross-talk' in io.logs[-2][1] and plant.k == 11


def test_two_different_support_samples_for_a_step_are_cross_talk(params):
    plant, io = make_plant(params)
    plant.on_support(5, params.dt, 0.01, 0.0, 0.0, 0.01, 0.0, 0.01, 0.0)
    assert plant.run() == 1
    assert 'two different support values for step 5' in io.logs[-2][1]


def test_diagnostics_level_follows_the_recent_window_and_counters_keep_totals(params):
    plant, io = make_plant(params)
    plant.apply_policy('command', 1, 0.0)
    plant.stats.commands_missed += 1
    plant.diagnostics(1)
    plant.diagnostics(2)
    (_, first, message, _), (_, second, _, values) = io.diagnostics
    assert first == WARN and 'command missing' in message
    assert second == OK and values['commands_missed'] == 1


def test_stop_request_ends_the_run_cleanly_at_a_step(params):
    plant, io = make_plant(params)
    original = io.publish_force

    def stop_at_12(k, force):
        original(k, force)
        if k == 12:
            io.stop_requested = 'SIGINT'
    io.publish_force = stop_at_12
    assert plant.run() == 0
    assert 'interrupted at step 13' in io.logs[-2][1]
    assert len(io.states) == 13


def test_realtime_holds_a_stale_command_and_counts_it(params):
    short = params.replace(dt=0.001, duration=0.05)
    plant, io = make_plant(short, mode='realtime', expect_command=True, command_timeout=0.005)
    io.command_hook = lambda k, force: k < 10 and plant.on_command(k, 7.0)
    assert plant.run() == 0
    applied = np.array([u for _, _, u in io.states[:short.steps]])
    assert np.all(applied == 7.0)                  # zero-order hold, also when stale
    assert plant.stats.commands_missed == short.steps - 10 - 5   # fresh for 5 ms
    # the last status sums the run up: degraded, although no diagnostics window was open
    _, level, message, values = io.diagnostics[-1]
    assert level == WARN and f'commands missed {short.steps - 15}' in message
    assert values['commands_missed'] == short.steps - 15


def test_last_status_of_a_clean_run_is_ok_and_of_an_interrupted_one_warn(params):
    short = params.replace(duration=0.2)
    plant, io = make_plant(short)
    assert plant.run() == 0
    assert io.diagnostics[-1][1:3] == (OK, 'run complete')
    plant, io = make_plant(short)
    original = io.publish_force
    io.publish_force = lambda k, f: (original(k, f), k == 3 and setattr(
        io, 'stop_requested', 'SIGINT'))
    assert plant.run() == 0
    assert io.diagnostics[-1][1] == WARN and 'SIGINT' in io.diagnostics[-1][2]


def test_realtime_start_gives_a_feedback_controller_f0_before_step_0(params):
    """F_0 goes out while priming, so a controller answering forces has u_0 in time
    (it waited the whole startup_timeout for u_0 before F_0 existed)."""
    short = params.replace(dt=0.001, duration=0.02)
    plant, io = make_plant(short, law=lambda k, force: -0.5 * force, mode='realtime',
                           expect_command=True, startup_timeout=30.0)
    spins = []                  # at the priming's t_0 and at the first step
    log, clock = io.log, io.publish_clock
    io.log = lambda level, text: (spins.append(io.spins) if 'first step' in text else None,
                                  log(level, text))
    io.publish_clock = lambda k: (spins.append(io.spins) if k == 0 else None, clock(k))
    assert plant.run() == 0
    assert [k for k, _ in io.forces] == list(range(short.steps + 1))     # F_0 once
    assert len(spins) == 2 and spins[0] == spins[1]   # the priming waited for nothing
    assert plant.stats.commands_missed == 0 and plant.stats.commands_used == short.steps
    s, s_dot = io.sample(0)
    integ = plant.integrator
    assert io.forces[0][1] == integ.contact_force(integ.z0, s[0], s_dot[0])
    assert io.states[0][2] == -0.5 * io.forces[0][1]                    # u_0 answered it


def test_parameters_defaults_are_the_reference_file():
    assert PantographParameters() == load_parameters()


def test_simulate_saturates_a_feedforward_file_as_the_plant_loop_does(params, tmp_path):
    """One saturation rule: `panto simulate --feedforward` of a file with commands beyond
    u_max equals the plant loop fed the same commands."""
    from types import SimpleNamespace

    from panto_sim.cli.simulate import run_simulation
    from panto_sim.formats.feedforward import Feedforward

    u = np.where(np.arange(params.steps) % 5 == 0, -1e300, 30.0)
    path = tmp_path / 'u.csv'
    Feedforward(dt=params.dt, u=u).write(str(path))
    args = SimpleNamespace(params=None, dt=params.dt, duration=params.duration,
                           feedforward=str(path), u_max=None)
    offline = run_simulation(args)
    plant, io = make_plant(params, law=lambda k, force: u[k], expect_command=True)
    assert plant.run() == 0
    assert np.array_equal(np.array([f for _, f in io.forces]), offline.contact_force)
    assert plant.gate.saturated == int(np.count_nonzero(u < -1000.0))


def test_report_histograms_share_their_bins():
    """Both runs of a report are binned alike, so the bar heights compare."""
    from panto_sim.report.stats import histogram_edges

    rng = np.random.default_rng(3)
    runs = [('a', None, rng.normal(-30, 15, 500)), ('b', None, rng.normal(-30, 0.7, 500))]
    edges = histogram_edges(runs)
    assert edges.shape == (61,)
    for _, _, force in runs:
        counts, _ = np.histogram(force, bins=edges)
        assert counts.sum() == force.size          # every sample in the shared range
    assert edges[0] == min(f.min() for _, _, f in runs)


def test_a_commanded_uplift_settles_the_plant_at_that_p1(params):
    """UpliftCommand through the plant loop: after the lag (tau = 0.3 s) the plant rides as
    the same plant with p1 = that value does (an independent run of the model)."""
    long = params.replace(duration=6.0)
    plant, io = make_plant(long, expect_command=True)

    def controller(k, force):
        plant.on_command(k, 0.0)
        plant.on_uplift(k, 3000.0 if k >= 10 else 0.0)

    io.command_hook = controller
    assert plant.run() == 0
    forces = np.array([f for _, f in io.forces])
    reference = simulate(long.replace(p1=3000.0)).contact_force
    last = slice(-50, None)                              # the last second: e^(-15) settled
    assert abs(forces[last].mean() - reference[last].mean()) < 1e-3 * abs(reference.mean())
    assert abs(forces[last].mean() - simulate(long).contact_force[last].mean()) > 1.0


def test_lockstep_waits_for_the_uplift_of_each_step_that_comes_after_the_command(params):
    """The uplift arrives on its own topic, after the command of the step: lockstep waits
    for it, so the run equals the one where both come together (bit for bit)."""
    def uplift_of(k):
        return 2500.0 + 10.0 * k if k % 7 else 0.0        # 0: "not commanded"

    together, io_a = make_plant(params, expect_command=True)
    io_a.uplift_publisher = True
    io_a.command_hook = lambda k, force: (together.on_command(k, 1.0),
                                          together.on_uplift(k, uplift_of(k)))
    assert together.run() == 0

    late, io_b = make_plant(params, expect_command=True)
    io_b.uplift_publisher = True
    pending = []
    io_b.command_hook = lambda k, force: (late.on_command(k, 1.0), pending.append(k))
    io_b.on_spin = lambda: pending and late.on_uplift(pending[0], uplift_of(pending.pop(0)))
    assert late.run() == 0
    assert late.uplift_missed == 0 and late.uplift.received >= params.steps * 6 // 7
    a = np.array([z for _, z, _ in io_a.states])
    b = np.array([z for _, z, _ in io_b.states])
    assert np.array_equal(a, b)
    assert not np.array_equal(a[-1], make_run_without_uplift(params)[-1])


def make_run_without_uplift(params):
    plant, io = make_plant(params, expect_command=True)
    io.command_hook = lambda k, force: plant.on_command(k, 1.0)
    assert plant.run() == 0
    return np.array([z for _, z, _ in io.states])


def test_an_incompatible_type_is_in_the_diagnostics_the_final_status_and_the_report(params):
    line = ('incompatible type on /pantograph/command: publisher /pi uses std_msgs/msg/'
            'Float64, panto uses panto_msgs/msg/ActuatorCommand')
    plant, io = make_plant(params.replace(duration=0.2))
    io.problems = [line]
    assert plant.run() == 0
    k, level, message, values = io.diagnostics[-1]
    assert level == 1 and line in message                    # WARN, naming it
    assert values['incompatible_types'] == 1 and values['incompatible_type_0'] == line
    assert plant.input_report().endswith('; ' + line)


def test_only_the_start_and_the_end_of_a_run_ask_the_whole_graph(params):
    """A whole-graph check costs 1-2 ms, more than a paced step's slack: the diagnostics of
    the loop take what the transport's watch has seen; the start (before step 0) and the
    end (the final status) ask the whole graph."""
    plant, io = make_plant(params.replace(duration=0.2))
    assert plant.run() == 0
    plant.diagnostics(plant.k)                               # as the loop does once a second
    steps = plant.steps
    assert io.refreshes[0] == (0, True) and (steps, True) in io.refreshes
    assert io.refreshes[-1] == (steps, False)
    assert [r for r in io.refreshes if r[1]] == [(0, True), (steps, True)]
