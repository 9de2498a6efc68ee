"""Hardware-in-the-loop run on a standard ROS 2 Jazzy install (the same nodes as `panto run`).

    ros2 launch panto_sim hil.launch.py mode:=lockstep controller:=feedforward duration:=10.0 \
        record:=/tmp/runs

Arguments: mode (lockstep|realtime), controller (none|feedforward|pid|external),
duration [s] and dt [s] (empty: the parameter file's), params_file, feedforward_file,
record (directory; empty: no recording), rtf (realtime factor), timeout_policy
(hold|zero|stop). The launch ends when the simulator finishes its run.
"""

import os

from launch import LaunchDescription
from launch.actions import (DeclareLaunchArgument, EmitEvent, OpaqueFunction,
                            RegisterEventHandler)
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

ARGUMENTS = {
    'mode': ('lockstep', 'lockstep or realtime'),
    'controller': ('none', 'none, feedforward, pid or external'),
    'duration': ('', 'simulated time [s]; empty: the parameter file'),
    'dt': ('', 'integration step [s]; empty: the parameter file'),
    'params_file': ('', 'model parameter file; empty: panto_sim/config/pantograph.yaml'),
    'feedforward_file': ('', 'feedforward CSV; empty: the shipped reference'),
    'record': ('', 'directory for the MCAP recording; empty: no recording'),
    'rtf': ('1.0', 'realtime mode: real-time factor'),
    'timeout_policy': ('hold', 'lockstep input timeout: hold, zero or stop'),
    'command_timeout': ('1.0', 'lockstep: wait for a command this long [s]'),
    'u_max': ('1000.0', 'actuator force limit [N]'),
    'realtime_priority': ('0', 'realtime: SCHED_FIFO priority of the simulator (0: off)'),
}


def _nodes(context):
    arg = {name: LaunchConfiguration(name).perform(context) for name in ARGUMENTS}
    share = FindPackageShare('panto_sim').perform(context)
    params_file = arg['params_file'] or os.path.join(share, 'config', 'pantograph.yaml')
    grid = {key: float(arg[key]) for key in ('dt', 'duration') if arg[key]}
    controller = arg['controller']
    lookahead = 50 if arg['mode'] == 'realtime' else 10
    peers = [params_file, grid, {'use_sim_time': True}]
    actions = []
    if arg['record']:
        actions.append(Node(package='panto_sim', executable='recorder', name='recorder',
                            parameters=[{'output': arg['record'].rstrip('/') + '/',
                                         'controller': controller}]))
    actions.append(Node(package='panto_sim', executable='catenary', name='catenary',
                        parameters=peers + [{'lookahead': lookahead}]))
    if controller == 'feedforward':
        ff = {'feedforward_file': arg['feedforward_file']} if arg['feedforward_file'] else {}
        actions.append(Node(package='panto_control', executable='feedforward',
                            name='feedforward',
                            parameters=peers + [{'lookahead': lookahead}, ff]))
    elif controller == 'pid':
        actions.append(Node(package='panto_control', executable='contact_force_pid',
                            name='contact_force_pid', parameters=peers))
    simulator = Node(package='panto_sim', executable='simulator', name='simulator',
                     output='screen',
                     parameters=[params_file, grid, {
                         'mode': arg['mode'], 'real_time_factor': float(arg['rtf']),
                         'timeout_policy': arg['timeout_policy'],
                         'command_timeout': float(arg['command_timeout']),
                         'u_max': float(arg['u_max']),
                         'realtime_priority': int(arg['realtime_priority']),
                         'expect_command': controller != 'none',
                         'startup_timeout': 300.0 if controller == 'external' else 30.0,
                         'wait_for_subscribers': 1 if arg['record'] else 0}])
    actions.append(simulator)
    actions.append(RegisterEventHandler(OnProcessExit(
        target_action=simulator, on_exit=[EmitEvent(event=Shutdown(reason='run finished'))])))
    return actions


def generate_launch_description():
    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default, description=text)
         for name, (default, text) in ARGUMENTS.items()] + [OpaqueFunction(function=_nodes)])
