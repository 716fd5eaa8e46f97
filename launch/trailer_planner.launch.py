"""Launch trailer_simulator and trailer_planner together, in one namespace.

Usage::

    ros2 launch trailer_planner_ros trailer_planner.launch.py \
        [trailers:=2] [namespace:=truck] [use_sim_time:=true] [params_file:=my.yaml]

Launch arguments:

* ``trailers``: n, given to both nodes (read-only parameter ``trailers``).
* ``namespace``: namespace of both nodes (empty: the root). Every topic and service
  of the nodes is relative (``<namespace>/cmd_vel``, ``<namespace>/trailer_planner/plan``),
  except ``/clock`` and ``/diagnostics``.
* ``use_sim_time``: ``true`` (default) makes the simulator publish ``/clock`` and the
  planner follow it; ``false`` runs both on the system clock (``publish_clock`` false).
* ``params_file``: a parameter file for both nodes (default: the package's
  ``config/params.yaml``, written for 2 trailers; its arrays need trailers + 3
  entries). ``none`` loads no file: the nodes' defaults.

The values given here are applied after the file's. docs/ros.md describes every
parameter.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

PACKAGE = 'trailer_planner_ros'


def _truth(text: str) -> bool:
    """Read a launch argument as a boolean ('true'/'false', '1'/'0')."""
    value = text.strip().lower()
    if value not in ('true', 'false', '1', '0'):
        raise ValueError(f'use_sim_time must be true or false, got {text!r}')
    return value in ('true', '1')


def _nodes(context) -> list:
    """Build the two nodes from the evaluated launch arguments."""
    trailers = int(LaunchConfiguration('trailers').perform(context))
    namespace = LaunchConfiguration('namespace').perform(context)
    sim_time = _truth(LaunchConfiguration('use_sim_time').perform(context))
    params_file = LaunchConfiguration('params_file').perform(context).strip()
    files = [] if params_file.lower() in ('', 'none') else [params_file]
    simulator = Node(
        package=PACKAGE, executable='trailer_simulator', name='trailer_simulator',
        namespace=namespace, output='screen', emulate_tty=True,
        parameters=files + [{'trailers': trailers, 'publish_clock': sim_time}])
    planner = Node(
        package=PACKAGE, executable='trailer_planner', name='trailer_planner',
        namespace=namespace, output='screen', emulate_tty=True,
        parameters=files + [{'trailers': trailers, 'use_sim_time': sim_time}])
    return [simulator, planner]


def generate_launch_description() -> LaunchDescription:
    """Return the launch description: the arguments, then the two nodes."""
    default_params = os.path.join(get_package_share_directory(PACKAGE), 'config',
                                  'params.yaml')
    return LaunchDescription([
        DeclareLaunchArgument('trailers', default_value='2',
                              description='number n of trailers (both nodes)'),
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of both nodes'),
        DeclareLaunchArgument('use_sim_time', default_value='true',
                              description='simulator publishes /clock, planner follows it'),
        DeclareLaunchArgument('params_file', default_value=default_params,
                              description='parameter file for both nodes (none: no file)'),
        OpaqueFunction(function=_nodes),
    ])
