"""Test helper: publishes what the panto node set publishes during a lockstep run.

``python tests/run_emulator.py --steps N [--dt S] [--rate STEPS_PER_S] [--controller sine]``

The trajectory is computed offline with the project's integrator (the same one the simulator
node runs), so a recording of this emulator must be reproduced exactly by
``panto resimulate``.  Per step k it publishes ``/catenary/support`` (k < N, with the RK4
stage samples), ``/pantograph/command`` (k < N, with ``--controller sine``),
``/pantograph/state``, ``/contact_force`` and ``/clock`` (k = 0..N), ``/diagnostics`` once
per simulated second, and once at start the transient-local ``/pantograph/run_info``.  It
waits until ``--subscribers`` subscriptions match every topic (``/clock`` only with
``--wait-clock``), prints one JSON line
``{"ready": true}``, publishes, and prints a JSON line with the counts published per topic.
With ``--hold`` it then keeps running until signalled.
"""

import argparse
import json
import math
import sys
import time

import numpy as np


def command_law(k, dt):
    """The emulated controller: a smooth force history [N]."""
    t = k * dt
    return 20.0 * math.sin(2 * math.pi * 1.515 * t) + 5.0 * math.cos(2 * math.pi * 0.5 * t)


def main(argv=None):
    parser = argparse.ArgumentParser()
    parser.add_argument('--steps', type=int, default=500)
    parser.add_argument('--dt', type=float, default=0.02)
    parser.add_argument('--rate', type=float, default=1000.0,
                        help='steps per second of wall time (0: as fast as possible)')
    parser.add_argument('--controller', choices=('none', 'sine'), default='sine')
    parser.add_argument('--subscribers', type=int, default=1)
    parser.add_argument('--hold', action='store_true')
    parser.add_argument('--wait-clock', action='store_true',
                        help='also wait for a /clock subscriber')
    parser.add_argument('--mode', default='lockstep')
    parser.add_argument('--keep-all', action='store_true',
                        help='publishers with KEEP_ALL history (block instead of dropping)')
    args = parser.parse_args(argv)

    from panto_sim.ros.node_main import use_fast_heartbeat

    use_fast_heartbeat()            # as the node set's publishers (before rclpy.init)
    import rclpy
    from builtin_interfaces.msg import Time
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rclpy.duration import Duration
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import String

    from panto_msgs.msg import ActuatorCommand, CatenaryState, ContactForce, PantographState
    from panto_sim.model.integrator import Integrator, support_stages
    from panto_sim.model.params import load_parameters

    params = load_parameters(None, dt=args.dt, duration=args.steps * args.dt)
    n = params.steps
    u = np.array([command_law(k, params.dt) for k in range(n)]) \
        if args.controller == 'sine' else np.zeros(n)
    traj = Integrator(params).run(u=u, steps=n)
    s_st, sd_st = support_stages(params, params.dt, n)

    rclpy.init()
    node = rclpy.create_node('panto_run_emulator')

    def qos(depth, latched=False):
        history = HistoryPolicy.KEEP_ALL if args.keep_all and not latched \
            else HistoryPolicy.KEEP_LAST
        return QoSProfile(depth=depth, history=history,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                                      else DurabilityPolicy.VOLATILE))

    pubs = {
        '/pantograph/state': node.create_publisher(PantographState, '/pantograph/state',
                                                   qos(1000)),
        '/contact_force': node.create_publisher(ContactForce, '/contact_force', qos(1000)),
        '/catenary/support': node.create_publisher(CatenaryState, '/catenary/support',
                                                   qos(1000)),
        '/clock': node.create_publisher(Clock, '/clock', qos(100)),
        '/diagnostics': node.create_publisher(DiagnosticArray, '/diagnostics', qos(10)),
        '/pantograph/run_info': node.create_publisher(String, '/pantograph/run_info',
                                                      qos(1, latched=True)),
    }
    if args.controller != 'none':
        pubs['/pantograph/command'] = node.create_publisher(
            ActuatorCommand, '/pantograph/command', qos(1000))
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline:
        if all(p.get_subscription_count() >= args.subscribers
               for name, p in pubs.items() if name != '/clock' or args.wait_clock):
            break
        rclpy.spin_once(node, timeout_sec=0.05)
    else:
        print(json.dumps({'error': 'no subscriber'}), flush=True)
        return 1
    time.sleep(0.3)  # let the matching settle on both sides
    print(json.dumps({'ready': True}), flush=True)

    counts = {name: 0 for name in pubs}

    from rclpy._rclpy_pybind11 import RCLError

    def publish(name, msg):
        """Publish; a keep-all writer whose subscribers have not acknowledged its history
        refuses the sample after its blocking time: then wait and publish it again."""
        for _ in range(600):
            try:
                pubs[name].publish(msg)
                break
            except RCLError:
                time.sleep(0.05)
        else:
            raise RuntimeError(f'{name}: not published for 30 s (no subscriber takes it)')
        counts[name] += 1

    info = {'parameters': params.to_dict(), 'params_digest': params.digest(),
            'mode': args.mode, 'dt': params.dt, 'duration': params.duration, 'steps': n}
    publish('/pantograph/run_info', String(data=json.dumps(info)))

    def stamp(k):
        ns = int(round(k * params.dt * 1e9))
        return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)

    t0 = time.monotonic()
    per_second = max(1, int(round(1.0 / params.dt)))
    for k in range(n + 1):
        if args.rate > 0:
            delay = t0 + k / args.rate - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        st = stamp(k)
        if k < n:
            sup = CatenaryState(step=k, s=float(s_st[k, 0]), s_dot=float(sd_st[k, 0]),
                                s_ddot=0.0, step_dt=params.dt, s_half=float(s_st[k, 1]),
                                s_dot_half=float(sd_st[k, 1]), s_end=float(s_st[k, 2]),
                                s_dot_end=float(sd_st[k, 2]))
            sup.header.stamp = st
            publish('/catenary/support', sup)
            if '/pantograph/command' in pubs:
                cmd = ActuatorCommand(step=k, force=float(u[k]))
                cmd.header.stamp = st
                publish('/pantograph/command', cmd)
        z = traj.z[k]
        state = PantographState(
            step=k, theta1=float(z[0]), theta2=float(z[1]), theta3=float(z[2]),
            x=float(z[3]), theta1_dot=float(z[4]), theta2_dot=float(z[5]),
            theta3_dot=float(z[6]), x_dot=float(z[7]),
            contact_force=float(traj.contact_force[k]), s=float(traj.s[k]),
            s_dot=float(traj.s_dot[k]), u=float(traj.u[k]),
            constraint_pos=float(traj.constraint_pos[k]),
            constraint_vel=float(traj.constraint_vel[k]))
        state.header.stamp = st
        publish('/pantograph/state', state)
        force = ContactForce(step=k, force=float(traj.contact_force[k]))
        force.header.stamp = st
        publish('/contact_force', force)
        publish('/clock', Clock(clock=st))
        if k % per_second == 0:
            diag = DiagnosticArray()
            diag.header.stamp = st
            diag.status = [DiagnosticStatus(level=DiagnosticStatus.OK, name='simulator',
                                            message='ok',
                                            values=[KeyValue(key='step', value=str(k))])]
            publish('/diagnostics', diag)
    elapsed = time.monotonic() - t0
    print(json.dumps({'counts': counts, 'elapsed': elapsed}), flush=True)
    try:
        if args.hold:
            while True:
                rclpy.spin_once(node, timeout_sec=0.1)
        else:                         # keep the writers alive until all is delivered
            for publisher in pubs.values():
                publisher.wait_for_all_acked(Duration(seconds=30.0))
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
