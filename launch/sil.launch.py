"""The SIL node graph on a ROS 2 install: ros2 launch flapping_sil sil.launch.py scenario:=...

Starts plant, mocap, pilot and autopilot with one scenario run and a params file
(config/sil_params.yaml by default); ``controller:=scheduled_pd`` swaps the autopilot and
``bag:=out/run/bag`` adds the logger, recording every topic to that bag folder (the
plant's tick 0 then waits for it); ``namespace:=/nimble1`` runs the graph in that
namespace, with its /clock remapped into it (several robots in one domain). As with
``flapping-sil run``, the run is the plant's: if the plant ends with an error (e.g. its
watchdog), the whole launch is shut down instead of leaving the other nodes waiting.
"""

from launch import LaunchContext, LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, LogInfo, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.events.process import ProcessExited
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

from flapping_sil.cli.graph import normalise_namespace


def _shutdown_if_failed(event: ProcessExited, context: LaunchContext) -> list | None:
    if event.returncode != 0:
        reason = f"plant exited with code {event.returncode}"
        return [LogInfo(msg=f"{reason}: stopping the graph"), EmitEvent(event=Shutdown(reason=reason))]
    return None


def generate_launch_description() -> LaunchDescription:
    share = FindPackageShare("flapping_sil")
    args = [
        DeclareLaunchArgument("scenario", default_value=PathJoinSubstitution(
            [share, "config", "scenarios", "step_30_nominal.yaml"]), description="scenario YAML"),
        DeclareLaunchArgument("run", default_value="0", description="run index (variant x repeat)"),
        DeclareLaunchArgument("params_file", default_value=PathJoinSubstitution(
            [share, "config", "sil_params.yaml"]), description="ROS parameters of the nodes"),
        DeclareLaunchArgument("controller", default_value="autopilot",
                              description="controller executable: autopilot or scheduled_pd"),
        DeclareLaunchArgument("bag", default_value="",
                              description="record every topic to this bag folder (must not exist); empty: no logger"),
        DeclareLaunchArgument("namespace", default_value="/",
                              description="namespace of every node (its topics and /clock move there), e.g. /nimble1"),
    ]
    return LaunchDescription(args + [OpaqueFunction(function=_graph)])


def _graph(context: LaunchContext) -> list:
    """The nodes, once the arguments are known: with a bag, they wait for the logger."""
    params = [LaunchConfiguration("params_file"),
              {"scenario": LaunchConfiguration("scenario"), "run": LaunchConfiguration("run")}]
    recording = LaunchConfiguration("bag").perform(context) != ""
    # with a bag, every node's first messages wait for the logger (nothing lost, topics in order)
    graph_params = [*params, {"wait_for_nodes": ["logger"]}] if recording else params
    namespace = normalise_namespace(LaunchConfiguration("namespace").perform(context))
    # each lockstep run owns its clock: a namespaced one publishes and reads it in its namespace
    placed = {"namespace": namespace, "remappings": [] if namespace == "/" else [("/clock", f"{namespace}/clock")]}
    plant = Node(package="flapping_sil", executable="plant", name="plant", parameters=graph_params, output="screen",
                 **placed)
    nodes = [plant]
    nodes += [Node(package="flapping_sil", executable=name, name=name, parameters=graph_params, output="screen",
                   **placed) for name in ("mocap", "pilot")]
    nodes.append(Node(package="flapping_sil", executable=LaunchConfiguration("controller"), name="autopilot",
                      parameters=graph_params, output="screen", **placed))
    if recording:
        nodes.append(Node(package="flapping_sil", executable="logger", name="logger",
                          parameters=[*params, {"bag": LaunchConfiguration("bag")}], output="screen", **placed))
    on_plant_exit = RegisterEventHandler(OnProcessExit(target_action=plant, on_exit=_shutdown_if_failed))
    return nodes + [on_plant_exit]
