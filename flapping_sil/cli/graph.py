"""Start the SIL node graph as separate processes, stream their logs, stop them cleanly.

What ``ros2 launch flapping_sil sil.launch.py`` does, for machines without ros2 launch:
one process per node, each given the same scenario and run; logs are prefixed with the
node's name; the run ends when the plant does (its last tick, or its watchdog); then
any node still running gets SIGTERM (rclpy shuts a node down on it as on SIGINT, and a
node still importing ends without a KeyboardInterrupt traceback), then SIGINT and SIGKILL
if it does not stop in time.
The exit status is non-zero if any node failed.

With ``namespace`` every node runs in it (``-r __ns:=NS``): the robot topics move with it
and ``/clock`` is remapped to ``NS/clock``, because each lockstep run owns its clock and
two runs in one domain must not publish one ``/clock`` (docs/architecture.md).

:func:`run_simulation` flies several robots in one simulation instead: one graph per robot
in its namespace, one global ``/clock`` from the clock node (``cli/simulation.py``).
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Sequence, TextIO

if TYPE_CHECKING:                       # cli.simulation imports this module
    from flapping_sil.cli.simulation import Robot

from flapping_sil.topics import ABANDONED_TEARDOWN_EXIT, MODES

# (name, module run with python -m); the plant comes first: the run ends with it.
NODES = (("plant", "flapping_sil.nodes.plant_node"), ("mocap", "flapping_sil.nodes.mocap_node"),
         ("pilot", "flapping_sil.nodes.pilot_node"), ("autopilot", "flapping_sil.nodes.autopilot_node"))


@dataclass
class Proc:
    name: str
    popen: subprocess.Popen
    stopped_by_us: bool = False
    role: str = ""               # plant | clock | logger
    ends_itself: bool = True     # false: runs until stopped (a simulation's logger)
    log: TextIO | None = None    # where an abandoned teardown is told (once)
    told: bool = False

    def poll(self) -> int | None:
        """Its exit status, None while it runs; a node that did its work and then abandoned
        a hung middleware teardown (topics.ABANDONED_TEARDOWN_EXIT) counts as 0."""
        code = self.popen.poll()
        if code != ABANDONED_TEARDOWN_EXIT:
            return code
        if self.log is not None and not self.told:
            self.log.write(f"[graph] {self.name}: its work was done; its middleware teardown hung and its "
                           "alarm ended it (where it hung: the traceback above)\n")
            self.told = True
        return 0


#: One or more name tokens (letters, digits, underscores; not starting with a digit).
_NAMESPACE = re.compile(r"^(/[A-Za-z_][A-Za-z0-9_]*)+$")


class NamespaceError(ValueError):
    """A namespace ROS would refuse; the message says what a valid one looks like."""


def normalise_namespace(namespace: str) -> str:
    """``nimble1`` or ``/nimble1`` -> ``/nimble1``; ``/`` or empty -> ``/`` (the root)."""
    ns = "/" + namespace.strip().strip("/") if namespace.strip().strip("/") else "/"
    if ns != "/" and not _NAMESPACE.match(ns):
        raise NamespaceError(f"namespace {namespace!r} is not valid: name tokens of letters, digits and "
                             "underscores, each starting with a letter or underscore, e.g. /nimble1 or /lab/nimble1")
    return ns


def namespace_args(namespace: str) -> list[str]:
    """ROS arguments that put a node of a lockstep run in ``namespace`` with its own clock."""
    ns = normalise_namespace(namespace)
    return [] if ns == "/" else ["-r", f"__ns:={ns}", "-r", f"/clock:={ns}/clock"]


def node_command(module: str, scenario: Path, run: int, extra: Sequence[str],
                 params_file: Path | None = None) -> list[str]:
    files = ["--params-file", str(params_file)] if params_file else []
    return [sys.executable, "-m", module, "--ros-args", *files,
            "-p", f"scenario:={scenario}", "-p", f"run:={run}", *extra]


#: "[node] configuration error: ..." as run_node prints it (every node loads the same files).
_CONFIG_ERROR = re.compile(r"^\[[^\]]+\] configuration error: (.*)$")


def _pump(proc: Proc, stream, sink, seen_errors: set[str], lock: threading.Lock) -> None:
    for line in iter(stream.readline, ""):
        error = _CONFIG_ERROR.match(line.strip())
        with lock:
            if error and error.group(1) in seen_errors:
                continue                       # the same configuration error, from another node
            if error:
                seen_errors.add(error.group(1))
            sink.write(f"[{proc.name}] {line}")
            sink.flush()


def run_graph(scenario: Path, run: int = 0, node_params: dict[str, list[str]] | None = None,
              controller: str | None = None, params_file: Path | None = None, bag: Path | None = None,
              grace_s: float = 10.0, log=sys.stdout, namespace: str = "/",
              keep_flying_unrecorded: bool = False, mode: str | None = None) -> int:
    """Run one scenario run through the node graph; return the graph's exit status.

    ``controller`` replaces the autopilot by another module (same topic contract,
    docs/controller-interface.md); ``bag`` adds the logger, recording to that folder;
    ``namespace`` runs the whole graph in it (module docstring); ``mode`` (lockstep or
    realtime; None: the params file's, else lockstep) is set on every node, whose QoS and
    clock depend on it. A node that fails stops
    the flight at once — the logger too, unless ``keep_flying_unrecorded`` — and the exit
    status is the plant's when it failed (3: its watchdog; 5: real time, late commands), else the failed node's (2: a
    configuration error), else 1."""
    ns_args = namespace_args(namespace)
    if mode is not None and mode not in MODES:
        raise ValueError(f"mode {mode!r} is not one of {', '.join(MODES)}")
    for name, assignments in (node_params or {}).items():
        if any(a.split(":=", 1)[0] == "mode" for a in assignments):
            # one node in real time and the rest in lockstep would not even match QoS
            raise ValueError(f"mode is the whole graph's: set it with --mode (run_graph(mode=...)), not as {name}:mode:=...")
    mode_args = [] if mode is None else ["-p", f"mode:={mode}"]
    nodes = [(n, controller if n == "autopilot" and controller else m) for n, m in NODES]
    node_params = dict(node_params or {})
    if bag is not None:
        nodes.insert(1, ("logger", "flapping_sil.nodes.logger_node"))
        node_params["logger"] = [*node_params.get("logger", []), f"bag:={Path(bag).resolve()}"]
        # the first messages wait for the recorder, which imports more and starts slower than
        # the rest: nothing is lost, and each topic is recorded in order
        for name in ("plant", "mocap", "pilot", "autopilot"):
            node_params[name] = ["wait_for_nodes:=[logger]", *node_params.get(name, [])]
    commands = []
    for name, module in nodes:
        extra = [*ns_args, *mode_args]
        for assignment in node_params.get(name, []):
            extra += ["-p", assignment]
        commands.append((name, node_command(module, scenario.resolve(), run, extra, params_file),
                         name if name in ("plant", "logger") else "", True))
    return _supervise(commands, log, grace_s, keep_flying_unrecorded)


#: A wingbeat-resolved robot's graph (four-bar, RoboBee): plant first (the run ends with it).
WINGBEAT_NODES = (("plant", "flapping_sil.nodes.wingbeat_plant_node"),
                  ("mocap", "flapping_sil.nodes.wingbeat_mocap_node"),
                  ("pilot", "flapping_sil.nodes.wingbeat_pilot_node"),
                  ("controller", "flapping_sil.nodes.wingbeat_controller_node"))
#: What such a graph's logger records (relative: they move with the namespace).
WINGBEAT_RECORDED = ("clock", "imu", "ground_truth", "mocap/odometry", "section_state", "pilot/velocity_setpoint",
                     "actuator_controls", "/tf", "/tf_static")


def run_wingbeat_graph(scenario: Path, node_params: dict[str, list[str]] | None = None, controller: str | None = None,
                      bag: Path | None = None, grace_s: float = 10.0, log=sys.stdout, namespace: str = "/",
                      keep_flying_unrecorded: bool = False) -> int:
    """Fly a wingbeat-resolved robot's scenario through its node graph (plant, mocap, pilot,
    once-per-wingbeat controller, with ``bag`` a logger); the exit rules of :func:`run_graph`.
    ``controller`` replaces the controller node by another module (same topics:
    section_state and pilot/velocity_setpoint in, actuator_controls out)."""
    unknown = set(node_params or {}) - {name for name, _ in WINGBEAT_NODES} - {"logger"}
    if unknown:
        raise ValueError(f"--param for node {sorted(unknown)[0]!r}: this graph has "
                         f"{', '.join(name for name, _ in WINGBEAT_NODES)} and logger")
    ns_args = namespace_args(namespace)
    node_params = dict(node_params or {})
    nodes = [(n, controller if n == "controller" and controller else m) for n, m in WINGBEAT_NODES]
    commands = []
    if bag is not None:
        logger_params = ["-p", f"bag:={Path(bag).resolve()}", "-p", f"topics:=[{','.join(WINGBEAT_RECORDED)}]"]
        for assignment in node_params.get("logger", []):
            logger_params += ["-p", assignment]
        commands.append(("logger", [sys.executable, "-m", "flapping_sil.nodes.logger_node", "--ros-args", *ns_args,
                                    *logger_params], "logger", False))
        for name in ("plant", "mocap"):         # their first messages wait for the recorder
            node_params[name] = ["wait_for_nodes:=[logger]", *node_params.get(name, [])]
    for name, module in nodes:
        extra = [*ns_args, "-p", f"scenario:={scenario.resolve()}"]
        for assignment in node_params.get(name, []):
            extra += ["-p", assignment]
        commands.insert(0 if name == "plant" else len(commands),
                        (name, [sys.executable, "-m", module, "--ros-args", *extra], name if name == "plant" else "", True))
    return _supervise(commands, log, grace_s, keep_flying_unrecorded)


def run_simulation(robots: Sequence[Robot], node_params: dict[str, list[str]] | None = None, controller: str | None = None,
                   params_file: Path | None = None, bag: Path | None = None, grace_s: float = 10.0,
                   log=sys.stdout, keep_flying_unrecorded: bool = False) -> int:
    """Fly several robots (``cli.simulation.Robot``: namespace, scenario, run) in one simulation
    on one ``/clock``; return its exit status, by the rules of :func:`run_graph`: a node that
    fails stops every robot at once, and the status is a failed plant's (3: its watchdog),
    else the failed node's (3: the clock node found a robot missing or stalled; 2: a
    configuration error), else 1. ``node_params`` keys: ``plant`` (every robot's),
    ``nimble1/plant`` (that robot's), ``clock``, ``logger``; ``bag``: one bag of every robot."""
    from flapping_sil.cli.simulation import simulation_nodes, with_params

    nodes = with_params(simulation_nodes(robots, bag, controller), dict(node_params or {}))
    files = ["--params-file", str(params_file)] if params_file else []
    commands = [(n.label, [sys.executable, "-m", n.module, "--ros-args", *files, *n.ros_args()], n.role,
                 n.ends_itself) for n in nodes]
    return _supervise(commands, log, grace_s, keep_flying_unrecorded)


def _supervise(commands: Sequence[tuple[str, list[str], str, bool]], log, grace_s: float,
               keep_flying_unrecorded: bool) -> int:
    """Start (name, argv, role, ends_itself) processes, watch them, stop them: the exit rules of run_graph."""
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    procs: list[Proc] = []
    seen_errors: set[str] = set()          # a configuration error is printed once, not once per node
    lock = threading.Lock()
    for name, argv, role, ends_itself in commands:
        popen = subprocess.Popen(argv, env=env, text=True,
                                 stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True)
        proc = Proc(name, popen, role=role, ends_itself=ends_itself, log=log)
        threading.Thread(target=_pump, args=(proc, popen.stdout, log, seen_errors, lock), daemon=True).start()
        procs.append(proc)
    plants = [p for p in procs if p.role == "plant"]
    failure: Proc | None = None
    try:
        while any(p.poll() is None for p in plants):
            failed = [p for p in procs if p.poll() not in (None, 0)
                      and not (keep_flying_unrecorded and p.role == "logger")]
            if failed:
                failure = failed[0]
                what = ("the flight is no longer recorded" if failure.role == "logger"
                        else "the flight cannot go on")
                log.write(f"[graph] {failure.name} exited with {failure.poll()}: {what}; "
                          "stopping the graph\n")
                break
            time.sleep(0.02)
        failed_plant = next((p for p in plants if p.poll() not in (0, None)), None)
        if failure is None and failed_plant is None:
            # a complete run: the others know its last tick and end by themselves (a
            # simulation's logger records until it is stopped, below)
            deadline = time.monotonic() + grace_s
            while time.monotonic() < deadline and any(p.poll() is None for p in procs if p.ends_itself):
                time.sleep(0.05)
        elif failure is None:
            log.write(f"[graph] {failed_plant.name} exited with {failed_plant.poll()}: stopping the graph\n")
    except KeyboardInterrupt:
        log.write("[graph] interrupted: stopping the graph\n")
    finally:
        # after a complete run, stragglers get time; after a failure, the flight stops now
        _stop(procs, log, fast=failure is not None or any(p.poll() not in (0, None) for p in plants))
    codes = {p.name: p.poll() for p in procs}
    bad = {n: c for n, c in codes.items() if c != 0 and not (c in _STOPPED_CODES and
                                                             next(p for p in procs if p.name == n).stopped_by_us)}
    for name, code in codes.items():
        log.write(f"[graph] {name}: exit {code}\n")
    # the plant's own status when it failed (3: its watchdog ended the run; with several, the one
    # that stopped the simulation, else the first), else the first failed node's (2: a
    # configuration error), else 1 (a node killed by a signal)
    failed_plants = [p for p in plants if bad.get(p.name, 0) > 0]
    if failed_plants:
        return (failure if failure in failed_plants else failed_plants[0]).poll()
    if failure is not None and failure.poll() > 0:
        return failure.poll()
    return 1 if bad else 0


#: Exit statuses of a node that our stop signal ended (by the signal, or 128 + it).
_STOPPED_CODES = (-signal.SIGTERM, 128 + signal.SIGTERM, -signal.SIGINT, 128 + signal.SIGINT)
#: How long a node may take to stop on SIGTERM before SIGINT, then SIGKILL [s]: after a
#: failure the flight must stop at once (the logger still gets time to close its bag);
#: after a complete run, a node still finishing on a loaded machine gets longer.
STOP_WAIT_S = 0.8
LOGGER_STOP_WAIT_S = 6.0
COMPLETE_STOP_WAIT_S = 5.0


def _stop(procs: list[Proc], log, fast: bool) -> None:
    for sig in (signal.SIGTERM, signal.SIGINT, signal.SIGKILL):
        alive = [p for p in procs if p.poll() is None]
        if not alive:
            return
        for p in alive:
            p.stopped_by_us = True
            log.write(f"[graph] sending {sig.name} to {p.name}\n")
            try:
                os.killpg(p.popen.pid, sig)
            except ProcessLookupError:
                pass
        start = time.monotonic()
        while any(p.poll() is None and time.monotonic() - start < _stop_wait(p, sig, fast) for p in alive):
            time.sleep(0.02)


def _stop_wait(proc: Proc, sig: signal.Signals, fast: bool) -> float:
    if sig == signal.SIGKILL:
        return 3.0
    if proc.role == "logger" and sig == signal.SIGTERM:
        return LOGGER_STOP_WAIT_S
    return STOP_WAIT_S if fast else COMPLETE_STOP_WAIT_S
