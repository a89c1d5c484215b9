"""A wingbeat-resolved robot's node graph (four-bar robot, RoboBee):
ros2 launch flapping_sil wingbeat.launch.py scenario:=fourbar_hover

Starts the robot's plant, its pilot and its once-per-wingbeat controller on one scenario:
``scenario:=`` a shipped scenario's name (share/flapping_sil/config/scenarios: fourbar_*,
robobee_*) or a path, ``controller:=`` a controller executable (default
wingbeat_controller; the contract: section_state and pilot/velocity_setpoint in,
actuator_controls out, docs/messages.md), ``namespace:=`` the graph in that namespace with its /clock remapped into
it, ``bag:=`` adds the logger (the plant's first message then waits for it). Arguments are
checked before a node starts (flapping_sil/cli/wingbeat_launch.py); a node that fails stops
the graph and ros2 launch exits 1.
"""

import os
from functools import partial
from pathlib import Path

from ament_index_python.packages import get_package_prefix, get_package_share_directory
from launch import LaunchContext, LaunchDescription
from launch.actions import DeclareLaunchArgument, LogInfo, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events.process import ProcessExited
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from flapping_sil.cli import wingbeat_launch as wingbeat
from flapping_sil.cli import launch_support as support

PACKAGE = "flapping_sil"


def generate_launch_description() -> LaunchDescription:
    share = Path(get_package_share_directory(PACKAGE))
    scenarios = ", ".join(wingbeat.shipped(share / "config" / "scenarios"))
    descriptions = {
        "scenario": ("fourbar_hover", f"a shipped scenario's name ({scenarios}) or a path to one"),
        "controller": ("wingbeat_controller", "controller executable (section_state, pilot/velocity_setpoint in; actuator_controls out)"),
        "namespace": ("/", "namespace of every node (its topics and /clock move there), e.g. /fourbar1"),
        "bag": ("", "record the graph's topics to this bag folder (must not exist); empty: no logger"),
    }
    args = [DeclareLaunchArgument(name, default_value=descriptions[name][0], description=descriptions[name][1])
            for name in wingbeat.ARGUMENTS]
    return LaunchDescription(args + [OpaqueFunction(function=_graph)])


def _graph(context: LaunchContext) -> list:
    share = Path(get_package_share_directory(PACKAGE))
    executables = support.package_executables(Path(get_package_prefix(PACKAGE)) / "lib" / PACKAGE)
    config = wingbeat.resolve({name: LaunchConfiguration(name).perform(context) for name in wingbeat.ARGUMENTS},
                              share / "config" / "scenarios", executables, Path(os.getcwd()))
    placed = {"namespace": config.namespace, "remappings": support.remappings(config.namespace)}
    actions = [LogInfo(msg=config.summary())]
    for executable, name, parameters in config.nodes():
        node = Node(package=PACKAGE, executable=executable, name=name, output="screen", parameters=[parameters],
                    **placed)
        actions.append(node)
        if name != "logger":
            actions.append(RegisterEventHandler(OnProcessExit(target_action=node, on_exit=partial(_on_exit, name))))
    return actions


def _on_exit(name: str, event: ProcessExited, context: LaunchContext) -> list:
    """A failing node stops the graph; the plant's end ends it (the logger then closes its bag)."""
    reason = support.exit_failure(name, event.returncode, context.is_shutdown)
    if reason:
        raise support.GraphFailure(reason)
    if name == "plant":
        from launch.actions import EmitEvent
        from launch.events import Shutdown

        return [EmitEvent(event=Shutdown(reason="the plant flew its last wingbeat"))]
    return []
