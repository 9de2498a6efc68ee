"""The receding-horizon controller (panto_control.mpc) and the pneumatic uplift input.

Truths used: the optimizer's own sensitivities (a general LU of the KKT system, another
code path), central finite differences of the horizon cost, the KKT conditions of the box
QP, eq. (1) and exact Hermite interpolation, the analytic solution of the first-order lag,
the adjoint-CG optimum of the offline problem, the plant's own static equilibrium.
"""

import math
import os
import time

import numpy as np
import pytest
import yaml

from panto_control.controllers.closed_loop import run_closed_loop
from panto_control.controllers.registry import ControllerContext, build_controller
from panto_control.mpc import condensing
from panto_control.mpc.config import MpcConfig, MpcConfigError, load_config
from panto_control.mpc.controller import Measurement, MpcController
from panto_control.mpc.horizon import HorizonProblem
from panto_control.mpc.solver import GaussNewtonSolver, box_qp
from panto_control.mpc.support import SupportPredictor
from panto_control.ocp import step_jacobians as ocp_step_jacobians
from panto_sim.model.integrator import Integrator, support_stages
from panto_sim.model.params import load_parameters
from panto_sim.model.uplift import UpliftActuator, UpliftInput, UpliftParameters

REF = load_parameters()


def write_config(tmp_path, **sections):
    path = os.path.join(tmp_path, 'mpc.yaml')
    with open(path, 'w', encoding='utf-8') as stream:
        yaml.safe_dump(sections, stream)
    return path


def closed_loop(plant, model, dt, duration, config_file, lookahead=400, **options):
    steps = int(round(duration / dt))
    context = ControllerContext(dt=dt, control_dt=dt, duration=duration, steps=steps,
                                model=model, support=support_stages(plant, dt, steps))
    controller = build_controller('mpc', context, {'config': config_file,
                                                   'lookahead': lookahead})
    return run_closed_loop(plant, controller, dt=dt, duration=duration, **options), controller


# ------------------------------------------------------------------------ sensitivities
def test_step_jacobians_equal_the_optimizers_lu_formulation():
    dt, n_sub, m = 0.004, 5, 6
    n = n_sub * m
    integ = Integrator(REF, dt=dt)
    s, sd = support_stages(REF, dt, n)
    u = np.random.default_rng(1).normal(0.0, 150.0, m)
    Z, F, dF = np.empty((n + 1, 8)), np.empty(n + 1), np.empty((n + 1, 8))
    Jz, Ju = np.empty((n, 8, 8)), np.empty((n, 8))
    condensing.horizon_sweep(integ.P, integ.z0, u, np.zeros(n), np.full(n, REF.p1), n_sub,
                              s, sd, dt, integ.dep, integ.ind, True, True, Z, F, dF, Jz, Ju)
    Z2, F2, dF2 = np.empty_like(Z), np.empty_like(F), np.empty_like(dF)
    Jz2, Ju2 = np.empty_like(Jz), np.empty_like(Ju)
    ocp_step_jacobians.simulate_sensitivities(integ.P, integ.z0, np.repeat(u, n_sub), s, sd, dt,
                                             integ.dep, integ.ind, True, Z2, F2, dF2, Jz2, Ju2)
    assert np.array_equal(Z, Z2) and np.array_equal(F, F2)      # the simulator's step
    assert np.abs(Jz - Jz2).max() <= 1e-11 * np.abs(Jz2).max()
    assert np.abs(Ju - Ju2).max() <= 1e-11 * np.abs(Ju2).max()


def small_problem(config=None, n_steps=None):
    config = config or MpcConfig(length=0.1, uplift_enabled=False)
    problem = HorizonProblem(REF, config)
    n = n_steps or config.intervals * config.substeps
    s, sd = support_stages(REF, config.model_dt, n)
    integ = Integrator(REF, dt=config.model_dt)
    problem.set_horizon(integ.z0, s, sd, np.full(n, REF.p1 + 15.0),
                        u_offset=np.linspace(-5.0, 5.0, n),
                        F_offset=np.linspace(0.0, 2.0, n + 1), terminal=True)
    return problem


def test_gauss_newton_gradient_equals_central_differences_of_the_cost():
    problem = small_problem(n_steps=23)                    # a cut last interval
    u = np.array([120.0, -80.0, 40.0, 10.0, -30.0])
    J, H, g = problem.linearize(u, with_z0=True)
    assert math.isclose(J, problem.cost(u), rel_tol=1e-14)
    for j in range(problem.intervals):
        e = np.zeros_like(u)
        e[j] = 1e-3
        fd = (problem.cost(u + e) - problem.cost(u - e)) / 2e-3
        assert abs(g[j] - fd) <= 1e-6 * abs(fd) + 1e-9
    assert np.allclose(H, H.T) and np.linalg.eigvalsh(H[:5, :5]).min() > 0


def test_horizon_cost_and_gradient_equal_the_multirate_offline_problem():
    """A second formulation: the offline multirate problem (PantographOCP, exact
    adjoint) started from the same state with the same support samples."""
    from panto_control.ocp.config import FeedforwardConfig
    from panto_control.ocp.problem import PantographOCP

    config = MpcConfig(length=0.2, uplift_enabled=False)          # 10 controls x 5 steps
    n = config.intervals * config.substeps
    t0 = 0.36
    s, sd = support_stages(REF, config.model_dt, n, t0)
    rng = np.random.default_rng(3)
    integ = Integrator(REF, dt=config.model_dt)
    z0 = integ.run(u=np.full(90, 40.0)).z[-1]                    # a state off the start
    mine = HorizonProblem(REF, config)
    mine.set_horizon(z0, s, sd, np.full(n, REF.p1), terminal=True)
    offline = PantographOCP(REF, FeedforwardConfig(horizon=0.2, control_dt=0.02, dt=0.004),
                            z0=z0, support=(s, sd))
    u = rng.normal(0.0, 100.0, config.intervals)
    J, _, g = mine.linearize(u)
    J_off, g_off = offline.cost_and_gradient(u)
    Z, F = offline.simulate(u)
    node0 = 0.5 * 0.5 * 0.004 * (float(np.sum(np.array(config.Q_z) * Z[0] ** 2))
                                 + config.Q_F * (F[0] - config.F_ref) ** 2)
    assert math.isclose(J + node0, J_off, rel_tol=1e-12)          # the same discrete cost
    assert np.abs(g - g_off).max() <= 1e-9 * np.abs(g_off).max()  # tangent vs adjoint


def test_box_qp_satisfies_the_kkt_conditions():
    rng = np.random.default_rng(7)
    for _ in range(20):
        A = rng.normal(size=(12, 12))
        H = A @ A.T + 0.1 * np.eye(12)
        g = rng.normal(size=12) * 10
        lo, hi = -np.abs(rng.normal(size=12)), np.abs(rng.normal(size=12))
        x = box_qp(H, g, lo, hi)
        grad = H @ x + g
        assert np.all(x >= lo - 1e-12) and np.all(x <= hi + 1e-12)
        free = (x > lo + 1e-9) & (x < hi - 1e-9)
        assert np.abs(grad[free]).max(initial=0.0) <= 1e-8 * (1 + np.abs(g).max())
        assert np.all(grad[np.isclose(x, lo)] >= -1e-8)       # lower bound: pushes outward
        assert np.all(grad[np.isclose(x, hi)] <= 1e-8)


def test_warm_start_needs_fewer_iterations_than_a_cold_start():
    config = MpcConfig(uplift_enabled=False, max_iter=30, tol=1e-2)
    mpc = MpcController(REF, config, 0.004, steps=500)
    s, sd = support_stages(REF, 0.004, 500)
    for j in range(500):
        mpc.support_sample(j, s[j], sd[j])
    integ = Integrator(REF, dt=0.004)
    z, state, force = integ.z0, None, math.nan
    cold, first_step_warm, first_step_cold = [], [], []
    for k in range(60):
        F = integ.contact_force(z, s[k, 0], sd[k, 0])
        if k % 5 == 0 and k > 0:
            shifted = mpc._shifted(config.intervals)
        u = mpc.command(Measurement(step=k, force=F, state=state, state_force=force)).u
        if k % 5 == 0 and k > 0:                          # the same problem, from zero
            solver = GaussNewtonSolver(mpc.problem, config.u_max, 30, 1e-2)
            result = solver.solve(np.zeros(config.intervals))
            assert result.converged and np.abs(result.u - mpc.warm).max() < 0.05
            cold.append(result.iterations)
            first_step_warm.append(np.linalg.norm(solver.solve(shifted, max_iter=1).u
                                                  - shifted))
            first_step_cold.append(np.linalg.norm(solver.solve(np.zeros(config.intervals),
                                                               max_iter=1).u))
        state, force = z, F
        z = integ.step(z, u, s[k], sd[k], k)
    warm = mpc.stats.iterations[1:]
    assert all(w <= c for w, c in zip(warm, cold)) and np.mean(warm) < np.mean(cold)
    assert np.mean(first_step_warm) < 0.5 * np.mean(first_step_cold)   # the RTI step


# ------------------------------------------------------------------------ deadline policy
def test_a_solve_past_its_deadline_applies_the_shifted_previous_plan():
    ticks = iter(np.arange(0.0, 1e4, 0.05))              # every solve "takes" 50 ms
    config = MpcConfig(uplift_enabled=False, deadline=0.01)
    mpc = MpcController(REF, config, 0.004, steps=100, clock=lambda: next(ticks))
    s, sd = support_stages(REF, 0.004, 100)
    for j in range(100):
        mpc.support_sample(j, s[j], sd[j])
    solutions, applied = [], []
    integ = Integrator(REF, dt=0.004)
    z, state = integ.z0, None
    for k in range(30):
        F = integ.contact_force(z, s[k, 0], sd[k, 0])
        before = mpc.warm.copy()
        fallback = mpc.fallback(k)[0].u if k % 5 == 0 else None
        u = mpc.command(Measurement(step=k, force=F, state=state)).u
        if k % 5 == 0:
            solutions.append(before)
            applied.append(u)
            assert u == fallback
        state = z
        z = integ.step(z, u, s[k], sd[k], k)
    assert mpc.stats.overruns == 6
    for previous, u in zip(solutions, applied):
        assert u == previous[1]                           # the old plan, one interval on
    assert applied[0] == 0.0 and applied[1] != 0.0


def test_the_command_record_follows_the_u_the_plant_applied():
    """A realtime plant holds the previous u when a command comes late: the controller
    takes the applied u (PantographState.u) into its record, so its predictions and
    disturbance estimates see what the plant did, not what it was told."""
    mpc = MpcController(REF, MpcConfig(uplift_enabled=False), 0.004, steps=100)
    s, sd = support_stages(REF, 0.004, 100)
    for j in range(100):
        mpc.support_sample(j, s[j], sd[j])
    integ = Integrator(REF, dt=0.004)
    z, state, held, applied = integ.z0, None, 0.0, math.nan
    commanded, plant_u = [], []
    for k in range(30):
        F = integ.contact_force(z, s[k, 0], sd[k, 0])
        u = mpc.command(Measurement(step=k, force=F, state=state, applied_u=applied)).u
        if k == 26:                                   # steps 20..25 observed by now
            assert [mpc.commands[j][0] for j in range(15, 26)] == plant_u[15:26]
        commanded.append(u)
        held = held if 20 <= k < 25 else u           # five commands "arrive late"
        plant_u.append(held)
        state, applied = z, held
        z = integ.step(z, held, s[k], sd[k], k)
    differs = sum(c != p for c, p in zip(commanded[:29], plant_u[:29]))
    assert differs >= 4 and mpc.stats.not_applied == differs


# ------------------------------------------------------------------------ support preview
def test_support_preview_exact_at_the_samples_interpolated_between():
    dt = 0.001
    s, sd = support_stages(REF, dt, 300)
    preview = SupportPredictor(REF.replace(f1=3.0), dt)   # the model's own f1 is wrong
    for j in range(300):
        preview.put(j, s[j], sd[j])
    s4, sd4 = preview.stages(0.02, 0.004, 50)            # model grid on the knots
    assert np.array_equal(s4[:, 0], s[20:220:4, 0]) and np.array_equal(s4[:, 1], s[22:222:4, 0])
    times = 0.0203 + 0.0017 * np.arange(100)            # between the knots
    s_q, sd_q = preview.values(times)
    from panto_sim.model.reference import support_motion
    s_true, sd_true, _ = support_motion(REF, times)
    assert np.abs(s_q - s_true).max() < 1e-8 and np.abs(sd_q - sd_true).max() < 2e-5
    s_far, _ = preview.values(np.array([0.5]))            # past the preview: the model
    assert s_far[0] == support_motion(REF.replace(f1=3.0), 0.5)[0] and preview.filled == 1


# ------------------------------------------------------------------------ uplift
def test_uplift_lag_is_the_exact_exponential_with_limits():
    lag = UpliftParameters(tau=0.3, p_min=2000.0, p_max=3600.0)
    actuator = UpliftActuator(2823.0, 0.004, lag)
    assert actuator.step(None) is None and actuator.step(0.0) is None   # not commanded
    means = [actuator.step(5000.0)] + [actuator.step(None) for _ in range(249)]
    t = 0.004 * np.arange(251)
    exact = 3600.0 + (2823.0 - 3600.0) * np.exp(-t / 0.3)               # clamped target
    assert abs(actuator.p1 - exact[-1]) < 1e-9
    integral = 3600.0 * 0.004 - (2823.0 - 3600.0) * 0.3 * np.diff(np.exp(-t / 0.3))
    assert np.abs(np.array(means) - integral / 0.004).max() < 1e-9     # exact step means


def test_uplift_input_takes_the_newest_command_at_or_before_the_step():
    plant = UpliftInput(2823.0, 0.001)
    assert [plant.p1_for(k) for k in range(3)] == [None] * 3      # never commanded
    plant.command(5, 0.0)                                          # the message default
    plant.command(4, float('nan'))
    assert plant.p1_for(3) is None and plant.received == 0
    plant.command(4, 3000.0)                                       # both late: they came
    plant.command(5, 3100.0)                                       # before step 6
    reference = UpliftActuator(2823.0, 0.001)
    assert plant.p1_for(6) == reference.step(3100.0)               # the newest wins
    assert plant.p1_for(7) == reference.step(None) and not plant.pending   # target held


def test_a_step_without_uplift_is_bit_identical_and_p1_enters_the_step():
    integ = Integrator(REF, dt=0.004)
    s, sd = support_stages(REF, 0.004, 1)
    z0 = integ.z0
    assert np.array_equal(integ.step(z0, 10.0, s[0], sd[0]),
                          integ.step(z0, 10.0, s[0], sd[0], p1=REF.p1))
    other = Integrator(REF.replace(p1=REF.p1 + 100.0), dt=0.004)
    assert np.array_equal(integ.step(z0, 10.0, s[0], sd[0], p1=REF.p1 + 100.0),
                          other.step(z0, 10.0, s[0], sd[0]))


# ------------------------------------------------------------------------ closed loop
@pytest.mark.slow
def test_exact_model_closed_loop_is_within_one_percent_of_the_offline_optimum(tmp_path):
    """The MPC at its defaults (50 Hz, 5 substeps) with a long horizon on the exact model
    against the adjoint-CG optimum of the multirate offline problem over the run."""
    from panto_control.ocp.config import FeedforwardConfig
    from panto_control.ocp.design import optimize_feedforward

    T, dt = 2.0, 0.004
    design = optimize_feedforward(REF, FeedforwardConfig(horizon=T, control_dt=0.02, dt=dt))
    J_opt = design.result.fun
    config = write_config(tmp_path, horizon={'length': 1.0, 'state_gain': 1.0},
                          uplift={'enabled': False})
    loop, controller = closed_loop(REF, REF, dt, T, config)
    u = loop.u[::5]                                       # one value per control interval
    assert np.array_equal(np.repeat(u, 5), loop.u)
    J_mpc = design.problem.cost(u)
    assert J_opt <= J_mpc <= 1.01 * J_opt
    parts, best = design.problem.evaluate(u), design.final
    controllable = parts['control'] + parts['force']      # without the ~3400 of z~ = 0
    assert controllable <= 1.01 * (best['control'] + best['force'])
    assert not controller.mpc.offset_free.inputs.theta.any()   # exact model: no residual


def test_offset_free_uplift_holds_the_mean_force_of_a_heavier_pan_head(tmp_path):
    plant = REF.replace(m5=1.2 * REF.m5)                  # uncontrolled mean -44 N
    config = write_config(tmp_path)
    loop, controller = closed_loop(plant, REF, 0.004, 4.0, config)
    assert abs(loop.force[-500:].mean() + 30.0) < 0.3      # the last 2 s
    assert loop.force[-500:].std() < 2.0
    # the plant's own equilibrium: the uplift it needs for -30 N (settled runs of the plant)
    from panto_control.mpc.offset_free import static_gains
    F_eq, g_p, _ = static_gains(plant)
    needed = plant.p1 + (-30.0 - F_eq) / g_p
    commanded = controller.mpc.offset_free.target
    assert abs(commanded - needed) < 0.02 * (needed - plant.p1)


def test_config_file_defaults_and_refusals(tmp_path):
    assert load_config() == MpcConfig()                   # the shipped file = the defaults
    for bad in ({'horizon': {'length': 0.03}}, {'solver': {'max_iterations': 3}},
                {'support': {'mode': 'guess'}}, {'uplift': {'p_min': 4000.0}}):
        with pytest.raises(MpcConfigError):
            load_config(write_config(tmp_path, **bad))


def test_robustness_command_writes_the_table(tmp_path, capsys):
    from panto_sim.cli.main import main

    cases = os.path.join(tmp_path, 'cases.yaml')
    with open(cases, 'w', encoding='utf-8') as stream:
        yaml.safe_dump({'run': {'dt': 0.004, 'duration': 0.4},
                        'cases': [{'name': 'heavy', 'scale': {'m5': 1.2}}]}, stream)
    out = os.path.join(tmp_path, 'out')
    assert main(['robustness', '--cases', cases, '--controllers', 'none,mpc', '--out', out,
                 '--no-plot']) == 0
    import csv
    with open(os.path.join(out, 'robustness.csv'), encoding='utf-8') as stream:
        rows = list(csv.DictReader(stream))
    assert [r['controller'] for r in rows] == ['none', 'mpc']
    assert float(rows[0]['reduction_pct']) == 0.0
    plant = REF.replace(m5=1.2 * REF.m5, dt=0.004, duration=0.4)
    force = Integrator(plant).run().contact_force
    assert math.isclose(float(rows[0]['std_continuous']), force.std(), rel_tol=1e-12)
    assert 'heavy' in capsys.readouterr().out
    with open(cases, 'w', encoding='utf-8') as stream:
        yaml.safe_dump({'cases': [{'name': 'x', 'scale': {'m9': 2.0}}]}, stream)
    assert main(['robustness', '--cases', cases, '--out', out]) == 2
    assert 'scale.m9: not a plant parameter' in capsys.readouterr().err


# ------------------------------------------------------------------------ the node set
def test_mpc_node_shows_itself_when_its_inputs_are_matched_and_survives_lost_preview(
        spawn, tmp_path):
    """The command publisher appears only once force, state and support publishers are
    matched (the run starts when the simulator sees it); preview samples that never came
    are filled by the model (it waited for them for ever), with one warning."""
    from hil_helpers import Listener, node_cmd

    from panto_msgs.msg import ActuatorCommand, CatenaryState, ContactForce, PantographState
    from panto_sim.hil.steps import stamp_of_step
    from panto_sim.model.reference import support_motion

    params = REF.replace(dt=0.004, duration=1.0)
    lookahead, lost = 20, 3
    log = open(os.path.join(tmp_path, 'mpc.log'), 'w+', encoding='utf-8')
    spawn(node_cmd('panto_control', 'mpc', use_sim_time=True, lookahead=lookahead,
                   dt=params.dt, duration=params.duration), stdout=log, stderr=log)
    catenary = Listener({'/pantograph/command': ActuatorCommand}, name='fake_catenary',
                        publishers={'/catenary/support': CatenaryState})
    plant = None
    try:
        node = catenary.node
        assert catenary.wait_for(lambda: node.count_subscribers('/catenary/support') > 0, 60)
        time.sleep(2.0)                            # matched to the support alone: hidden
        assert node.count_publishers('/pantograph/command') == 0
        plant = Listener({}, name='fake_simulator',
                         publishers={'/contact_force': ContactForce,
                                     '/pantograph/state': PantographState})
        assert catenary.wait_for(lambda: node.count_publishers('/pantograph/command') == 1, 30)
        assert catenary.wait_for(lambda: catenary.publishers['/catenary/support']
                                 .get_subscription_count() > 0, 10)
        for k in range(lost, lookahead + 1):        # steps 0..lost-1 never published
            s, s_dot, s_ddot = support_motion(params, np.array([k * params.dt]))
            msg = CatenaryState(step=k, s=float(s[0]), s_dot=float(s_dot[0]),
                                s_ddot=float(s_ddot[0]), step_dt=0.0)
            msg.header.stamp.sec, msg.header.stamp.nanosec = stamp_of_step(k, params.dt)
            catenary.publishers['/catenary/support'].publish(msg)
        assert plant.wait_for(lambda: plant.publishers['/contact_force']
                              .get_subscription_count() > 0, 10)
        force = ContactForce(step=0, force=-30.0)
        force.header.stamp.sec, force.header.stamp.nanosec = stamp_of_step(0, params.dt)
        plant.publishers['/contact_force'].publish(force)
        commands = catenary.messages['/pantograph/command']
        assert catenary.wait_for(lambda: any(m.step == 0 for m in commands), 30), log.read()
    finally:
        catenary.close()
        if plant is not None:
            plant.close()
    assert all(math.isfinite(m.force) for m in commands)
    log.seek(0)
    text = log.read()
    assert f'{lost} support sample(s) of steps 0..{lost - 1} never arrived' in text, text


@pytest.mark.slow
def test_lockstep_mpc_runs_are_bit_identical_and_equal_the_offline_loop(spawn, tmp_path):
    from hil_helpers import TOPICS, Listener, finish, forces_by_step, node_cmd

    params = REF.replace(dt=0.004, duration=1.0)
    grid = {'dt': params.dt, 'duration': params.duration}
    lookahead = 40
    runs = []
    for run in range(2):
        listener = Listener(TOPICS, name=f'mpc_listener_{run}')
        logs = {name: open(os.path.join(tmp_path, f'{name}{run}.log'), 'w+', encoding='utf-8')
                for name in ('catenary', 'mpc', 'simulator')}
        peers = []
        try:
            peers.append(spawn(node_cmd('panto_sim', 'catenary', use_sim_time=True,
                                        lookahead=lookahead, **grid),
                               stdout=logs['catenary'], stderr=logs['catenary']))
            peers.append(spawn(node_cmd('panto_control', 'mpc', use_sim_time=True,
                                        lookahead=lookahead, **grid),
                               stdout=logs['mpc'], stderr=logs['mpc']))
            # the state subscribers: the MPC and the listener (whose contact-force reader,
            # created first, is then matched too); the run starts once both are
            simulator = spawn(node_cmd('panto_sim', 'simulator', wait_for_subscribers=2,
                                       expect_command=True, startup_timeout=120.0, **grid),
                              stdout=logs['simulator'], stderr=logs['simulator'])
            finish(simulator, logs, timeout=300)
            # the simulator flushed to every matched reader before exiting: what is left is
            # the listener thread's delivery, which a busy machine may delay
            assert listener.wait_for(lambda listener=listener: len(
                listener.messages['/pantograph/state']) >= params.steps + 1)
        finally:
            listener.close()
            for peer in peers:                            # no node of this run in the next
                peer.terminate()
                peer.wait(timeout=30)
        forces = forces_by_step(listener)
        states = {m.step: m for m in listener.messages['/pantograph/state']}
        runs.append((np.array([forces[k] for k in range(params.steps + 1)]),
                     np.array([states[k].u for k in range(params.steps)])))
    assert np.array_equal(runs[0][0], runs[1][0]) and np.array_equal(runs[0][1], runs[1][1])
    loop, controller = closed_loop(params, REF, params.dt, params.duration, '',
                                   lookahead=lookahead)
    assert np.abs(runs[0][0] - loop.force).max() <= 1e-9
    assert np.array_equal(runs[0][1], loop.u)
    assert controller.mpc.offset_free.target is not None      # the uplift was commanded


@pytest.mark.slow
def test_lockstep_mpc_run_on_the_elastic_line_equals_the_offline_loop(tmp_path, ros_env):
    """``panto run --catenary elastic --controller mpc``: the node set (simulator, catenary,
    mpc node with its catenary preview, recorder) gives the offline elastic closed loop's
    F and u bit for bit, the uplift commanded."""
    from helpers import panto, write_short_line

    from panto_control.controllers.elastic_loop import elastic_mpc, run_elastic_closed_loop
    from panto_sim.catenary.description import load_catenary
    from panto_sim.catenary.line import ElasticLine
    from panto_sim.recording.reader import open_run

    line = write_short_line(tmp_path)
    dt, duration = 0.001, 0.3
    result = panto('run', '--catenary', f'elastic:{line}', '--controller', 'mpc',
                   '--duration', duration, '--record', tmp_path, '--name', 'mpc',
                   env=ros_env)
    assert result.returncode == 0, result.stdout + result.stderr
    run_file = open_run(str(tmp_path / 'mpc.mcap'))
    params = REF.replace(dt=dt, duration=duration)
    description = load_catenary(line)
    controller = elastic_mpc(REF.replace(dt=dt), load_config(), description, dt, params.steps)
    loop = run_elastic_closed_loop(params, controller, ElasticLine(description, dt),
                                   duration=duration, support_sink=controller.support_sample)
    force = run_file.contact_force()
    logs = result.stdout + ''.join(                       # what a failure is explained by
        f'\n--- {log.name}\n' + log.read_text()[-3000:]
        for log in sorted((tmp_path / 'logs' / 'mpc').glob('*.log')))
    assert np.array_equal(force['step'], np.arange(params.steps + 1)), logs
    assert np.array_equal(force['force'], loop.force), logs
    state = run_file.series('/pantograph/state', ('u',))
    assert np.array_equal(state['u'][:params.steps], loop.u), logs
    uplift = run_file.series('/pantograph/uplift', ('uplift',))['uplift']
    assert controller.mpc.offset_free.target is not None and np.any(uplift > 0)
