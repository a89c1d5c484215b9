"""Several robots in one simulation on a ROS 2 install:
ros2 launch flapping_sil multi_robot.launch.py robots:=nimble1,nimble2

``robots`` lists the robots, comma-separated, as ``flapping-sil run --robot`` takes them:
``NAME[=SCENARIO][@RUN]`` (e.g. ``robots:=nimble1,nimble2=/path/step_45.yaml@1``); a robot
without its own scenario or run flies ``scenario:=`` / ``run:=``. Each robot's graph runs in
its namespace with its plant arbitrated, and the clock node publishes the one global
/clock (docs/architecture.md, Multi-robot simulation); ``bag:=DIR`` adds one logger that
records every robot into one bag; ``controller:=scheduled_pd`` swaps every robot's
autopilot. The nodes are those of ``flapping_sil.cli.simulation.simulation_nodes`` (the list
``flapping-sil run --robot`` starts, tested there), and so is the stop rule: a node that
fails shuts the whole launch down, and once every node that ends by itself has ended the
launch shuts down, which closes the bag.
"""

import os
from pathlib import Path

from ament_index_python.packages import get_package_share_directory

from launch import LaunchContext, LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, LogInfo, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.events.process import ProcessExited
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

from flapping_sil.cli.launch_support import GraphFailure, resolve_robots
from flapping_sil.cli.simulation import ExitWatch, simulation_nodes


def generate_launch_description() -> LaunchDescription:
    share = FindPackageShare("flapping_sil")
    args = [
        DeclareLaunchArgument("robots", default_value="nimble1,nimble2",
                              description="robots, comma-separated: NAME[=SCENARIO][@RUN]"),
        DeclareLaunchArgument("scenario", default_value="step_30_nominal",
                              description="scenario of robots without one: a shipped name or a YAML path"),
        DeclareLaunchArgument("run", default_value="0", description="run index of robots without one"),
        DeclareLaunchArgument("params_file", default_value=PathJoinSubstitution(
            [share, "config", "sil_params.yaml"]), description="ROS parameters of the nodes (/**/NODE keys)"),
        DeclareLaunchArgument("controller", default_value="autopilot",
                              description="controller executable of every robot: autopilot or scheduled_pd"),
        DeclareLaunchArgument("bag", default_value="",
                              description="record every robot to this bag folder (must not exist); empty: no logger"),
    ]
    return LaunchDescription(args + [OpaqueFunction(function=_simulation)])


def _simulation(context: LaunchContext) -> list:
    """The nodes, once the arguments are known; each one's exit goes to the stop rule."""
    share = Path(get_package_share_directory("flapping_sil"))
    robots = resolve_robots(*(LaunchConfiguration(name).perform(context) for name in ("robots", "scenario", "run")),
                            share / "config" / "scenarios", Path(os.getcwd()))
    bag = LaunchConfiguration("bag").perform(context)
    specs = simulation_nodes(robots, Path(bag) if bag else None)
    controller = LaunchConfiguration("controller").perform(context)
    params_file = LaunchConfiguration("params_file")
    watch = ExitWatch(specs)
    actions = []
    for spec in specs:
        node = Node(package="flapping_sil", executable=controller if spec.name == "autopilot" else spec.name,
                    name=spec.name, namespace=spec.namespace, parameters=[params_file, dict(spec.parameters)],
                    output="screen")
        actions += [node, RegisterEventHandler(OnProcessExit(
            target_action=node, on_exit=lambda event, context, label=spec.label: _stop_if(watch, label, event, context)))]
    return actions


def _stop_if(watch: ExitWatch, label: str, event: ProcessExited, context: LaunchContext) -> list | None:
    decision = watch.launch_decision(label, event.returncode, context.is_shutdown)
    if decision is None:
        return None
    what, reason = decision
    if what == "fail":
        raise GraphFailure(reason)          # launch shuts down and exits 1 (a Shutdown event exits 0)
    return [LogInfo(msg=reason), EmitEvent(event=Shutdown(reason=reason))]
