"""The SIL node graph on a ROS 2 install: ros2 launch flapping_sil sil.launch.py scenario:=step_15

Starts plant, mocap, pilot and a controller with one scenario run and a params file:
``scenario:=`` a shipped scenario's name (share/flapping_sil/config/scenarios) or a path,
``run:=`` its run index, ``mode:=realtime`` the plant on the wall clock (set on every
node, whose QoS and clock depend on it), ``controller:=`` any
controller executable of the package, ``namespace:=/nimble1`` the whole graph in that
namespace with its /clock remapped into it, ``bag:=out/run/bag`` adds the logger
(every node's first message then waits for it), ``params_file:=`` the nodes' parameters
(config/sil_params.yaml by default). ``ros2 launch flapping_sil sil.launch.py --show-args``
describes them.

Every argument is checked before a node starts (flapping_sil/cli/launch_support.py): a bad
value ends the launch with one line and exit status 1, instead of each node failing with
the same message. As with ``flapping-sil run``, the run is the plant's: a node that exits
with an error (the plant's watchdog, a crashed controller, a logger that cannot write)
stops the graph and ``ros2 launch`` exits 1 (launch returns 0 or 1, not the node's code).
"""

import os
from functools import partial
from pathlib import Path

from ament_index_python.packages import get_package_prefix, get_package_share_directory
from launch import LaunchContext, LaunchDescription
from launch.actions import DeclareLaunchArgument, LogInfo, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events.process import ProcessExited
from launch.logging import get_logger
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from flapping_sil.cli import launch_support as support

PACKAGE = "flapping_sil"


def generate_launch_description() -> LaunchDescription:
    share = Path(get_package_share_directory(PACKAGE))
    scenarios = ", ".join(support.shipped_scenarios(share / "config" / "scenarios"))
    descriptions = {
        "scenario": ("step_30_nominal", f"a shipped scenario's name ({scenarios}) or a path to a scenario YAML"),
        "run": ("0", "index of the run to fly (variant x repeat), 0 .. the scenario's runs - 1"),
        "mode": ("", "the graph's mode, set on every node: lockstep (sim time, each tick waits for the "
                     "controller) or realtime (the plant at 512 Hz of wall time); empty: the params file's, else lockstep"),
        "controller": ("autopilot", "controller executable of flapping_sil, e.g. autopilot or scheduled_pd"),
        "namespace": ("/", "namespace of every node (its topics and /clock move there), e.g. /nimble1"),
        "bag": ("", "record every topic to this bag folder (must not exist); empty: no logger"),
        "params_file": (str(share / "config" / "sil_params.yaml"), "ROS parameters of the nodes (ros__parameters "
                        "YAML; plain node names such as plant: also apply in a namespace)"),
    }
    args = [DeclareLaunchArgument(name, default_value=descriptions[name][0], description=descriptions[name][1])
            for name in support.ARGUMENTS]
    return LaunchDescription(args + [OpaqueFunction(function=_graph)])


def _graph(context: LaunchContext) -> list:
    """The nodes, once every argument is checked (a bad one raises: one line, exit 1)."""
    unknown = support.unknown_arguments(context.argv)
    if unknown:
        get_logger("sil.launch.py").warning(
            f"ignoring argument(s) {', '.join(unknown)}: sil.launch.py takes {', '.join(support.ARGUMENTS)}")
    share = Path(get_package_share_directory(PACKAGE))
    executables = support.package_executables(Path(get_package_prefix(PACKAGE)) / "lib" / PACKAGE)
    config = support.resolve({name: LaunchConfiguration(name).perform(context) for name in support.ARGUMENTS},
                             share / "config" / "scenarios", executables, Path(os.getcwd()))
    placed = {"namespace": config.namespace, "remappings": support.remappings(config.namespace)}
    actions = [LogInfo(msg=config.summary())]
    for name in config.nodes:
        executable = config.controller if name == "autopilot" else name
        node = Node(package=PACKAGE, executable=executable, name=name, output="screen",
                    parameters=support.node_parameters(config, name), **placed)
        actions += [node, RegisterEventHandler(OnProcessExit(target_action=node, on_exit=partial(_on_exit, name)))]
    return actions


def _on_exit(name: str, event: ProcessExited, context: LaunchContext) -> None:
    """A node that fails stops the graph; raised here, launch shuts down and exits 1."""
    reason = support.exit_failure(name, event.returncode, context.is_shutdown)
    if reason:
        raise support.GraphFailure(reason)
