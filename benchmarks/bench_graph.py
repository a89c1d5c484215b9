"""Node-graph speed: the lockstep graph's real-time factor against the bare DDS floor.

1. the floor: a bare two-process rclpy round trip (publish, echo in another process,
   receive), the least one lockstep tick costs, measured in this run, and the CPU both
   processes spend on it;
2. the full lockstep graph (plant, mocap, pilot, autopilot and the logger recording every
   topic, as separate processes) flying the nominal 30° step at 512 Hz: real-time factor
   from the plant's report;
3. the CPU the graph's processes spend per tick, all nodes together and by node: the CPU
   time of a 5 s flight minus that of a 0.25 s one (start-up, imports, compilation
   cancel), over the ticks between; with the CPU budget a real-time factor of 5 leaves on
   this machine, and the CPU of one bare delivery (half the round trip of 1);
4. the graph of (2) with the one-tick computation delay (``engine.command_delay_ticks: 1``,
   as the batch engine models it), where the plant publishes tick k+1 while the
   autopilot still works on tick k; and the graph of (2) with /clock at every tick
   instead of every 8th (the plant's ``clock_rate_hz``), side by side;
5. real time: ``--realtime-flights`` flights of the nominal step (recorded), each with
   its command-latency histogram, the ticks that flew a late command (the timing
   contract, engine/realtime.py), the plant's late steps and the largest pitch
   difference from the lockstep flight (the batch engine, which the lockstep graph
   equals to 1e-9 rad); with ``--hogs N``, as many busy processes beside it.
Prints them, the ratios, and one JSON line per headline figure.
Usage: python benchmarks/bench_graph.py [--round-trips 2000] [--realtime-flights 3] [--hogs 0]
"""

from __future__ import annotations

import argparse
import io
import json
import os
import re
import resource
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import rclpy
from std_msgs.msg import UInt64

from flapping_sil.cli.graph import run_graph
from flapping_sil.nodes.common import LOCKSTEP_QOS
from flapping_sil.paths import config_dir

RATE = 512.0
ECHO = """
import rclpy
from rclpy.executors import ExternalShutdownException
from std_msgs.msg import UInt64
from flapping_sil.nodes.common import LOCKSTEP_QOS
rclpy.init()
node = rclpy.create_node("bench_echo")
pub = node.create_publisher(UInt64, "/bench/pong", LOCKSTEP_QOS)
node.create_subscription(UInt64, "/bench/ping", pub.publish, LOCKSTEP_QOS)
try:
    rclpy.spin(node)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
"""


def _cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def round_trips_per_second(n: int) -> tuple[float, float]:
    """(round trips per second, CPU seconds per round trip of both processes)."""
    echo = subprocess.Popen([sys.executable, "-c", ECHO], env=dict(os.environ))
    rclpy.init()
    node = rclpy.create_node("bench_ping")
    got = []
    pub = node.create_publisher(UInt64, "/bench/ping", LOCKSTEP_QOS)
    node.create_subscription(UInt64, "/bench/pong", lambda m: got.append(m.data), LOCKSTEP_QOS)
    try:
        deadline = time.monotonic() + 60
        while (pub.get_subscription_count() < 1 or node.count_publishers("/bench/pong") < 1) and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        for warm in range(50):
            pub.publish(UInt64(data=warm))
            while not got or got[-1] != warm:
                rclpy.spin_once(node, timeout_sec=1.0)
        t0, cpu0 = time.perf_counter(), time.process_time() + _cpu_seconds(echo.pid)
        for k in range(n):
            pub.publish(UInt64(data=1000 + k))
            while got[-1] != 1000 + k:
                rclpy.spin_once(node, timeout_sec=1.0)
        wall, cpu = time.perf_counter() - t0, time.process_time() + _cpu_seconds(echo.pid) - cpu0
        return n / wall, cpu / n
    finally:
        node.destroy_node()
        rclpy.shutdown()
        echo.send_signal(signal.SIGINT)
        echo.wait(timeout=10)


def nominal_scenario(folder: Path, duration_s: float = 5.0, command_delay_ticks: int = 0) -> Path:
    """The nominal step scenario, ``duration_s`` long with that computation delay, written to ``folder``."""
    nominal = config_dir() / "scenarios" / "step_30_nominal.yaml"
    text = (nominal.read_text().replace("duration_s: 5.0", f"duration_s: {duration_s}")
            .replace("  substeps: 1\n", f"  substeps: 1\n  command_delay_ticks: {command_delay_ticks}\n"))
    for params in ("nimble", "autopilot"):
        text = text.replace(f"params: {params}/", f"params: {nominal.parent.parent / params}/")
    scenario = folder / nominal.name
    scenario.write_text(text)
    return scenario


class NodeCpu:
    """CPU seconds of each node process of a running graph (this process's children, by
    their module), sampled from /proc while they run: a node's last sample before it exits."""

    def __init__(self, period_s: float = 0.01) -> None:
        self.period_s = period_s
        self.seconds: dict[str, float] = {}
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._sample, daemon=True)

    def __enter__(self) -> "NodeCpu":
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._done.set()
        self._thread.join()

    def _sample(self) -> None:
        me = str(os.getpid())
        while not self._done.is_set():
            for pid in filter(str.isdigit, os.listdir("/proc")):
                try:
                    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
                    argv = Path(f"/proc/{pid}/cmdline").read_text().split("\0")
                except OSError:
                    continue                     # gone meanwhile
                module = next((a for a in argv if a.startswith("flapping_sil.nodes.")), None)
                if fields[1] == me and module is not None:      # (an exited child has no cmdline)
                    node = module.rsplit(".", 1)[1].removesuffix("_node")
                    self.seconds[node] = max(self.seconds.get(node, 0.0), _cpu_seconds(int(pid)))
            self._done.wait(self.period_s)


def graph_flight(duration_s: float = 5.0, command_delay_ticks: int = 0,
                 plant_params: tuple[str, ...] = ()) -> tuple[float, float, int, dict[str, float]]:
    """(real-time factor, CPU seconds of all node processes, ticks, CPU seconds by node) of
    one recorded flight of the nominal scenario, ``duration_s`` long, with that computation
    delay and those plant parameters."""
    log = io.StringIO()
    with tempfile.TemporaryDirectory() as tmp:
        scenario = nominal_scenario(Path(tmp), duration_s, command_delay_ticks)
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        with NodeCpu() as nodes:
            code = run_graph(scenario, 0, bag=Path(tmp) / "bag", log=log,
                             node_params={"plant": list(plant_params)} if plant_params else None)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
    text = log.getvalue()
    match = re.search(r"run complete: (\d+) ticks, .*real-time factor ([0-9.]+)", text)
    if code != 0 or match is None:
        raise SystemExit(f"graph run failed:\n{text[-3000:]}")
    cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    return float(match.group(2)), cpu, int(match.group(1)), nodes.seconds


def realtime_flight(lockstep_theta, duration_s: float = 5.0) -> dict:
    """One recorded real-time flight of the nominal step: its timing report and the largest
    |theta - theta_lockstep| over the ticks."""
    import math

    from flapping_sil.bags.reader import iter_decoded, stamp_ns
    from flapping_sil.frames import quaternion_to_pitch

    log = io.StringIO()
    with tempfile.TemporaryDirectory() as tmp:
        scenario = nominal_scenario(Path(tmp), duration_s)
        code = run_graph(scenario, 0, bag=Path(tmp) / "bag", log=log, mode="realtime")
        theta = {}
        for raw, msg in iter_decoded(Path(tmp) / "bag", ["/ground_truth"]):
            q = msg.pose.pose.orientation
            theta[round(stamp_ns(msg) * 1e-9 * RATE)] = quaternion_to_pitch(q.w, q.x, q.y, q.z)
    out = log.getvalue()
    timing = re.search(r"timing: (\d+) of (\d+) ticks flew a late command(?: \(up to (\d+) ticks late\))?, "
                       r"(\d+) late plant steps; command latency (.*) \(max ([0-9.]+) ms\)", out)
    if timing is None:
        raise SystemExit(f"real-time run reported no timing (exit {code}):\n{out[-3000:]}")
    ticks = sorted(theta)
    worst = max(abs(theta[k] - lockstep_theta[k]) for k in ticks) if ticks else math.nan
    return {"code": code, "late_command_ticks": int(timing.group(1)), "steps": int(timing.group(2)),
            "most_ticks_late": int(timing.group(3) or 0), "late_steps": int(timing.group(4)),
            "histogram": timing.group(5), "latency_max_ms": float(timing.group(6)),
            "max_pitch_error_deg": math.degrees(worst), "ticks_recorded": len(ticks)}


HOG = "while True: pass"


def realtime_flights(n: int, hogs: int, duration_s: float = 5.0) -> list[dict]:
    from flapping_sil.engine.batch import simulate
    from flapping_sil.engine.scenario import build_runs, load_scenario

    with tempfile.TemporaryDirectory() as tmp:          # the lockstep flight, once for all
        loaded = load_scenario(nominal_scenario(Path(tmp), duration_s))
    lockstep = simulate(build_runs(loaded)[:1], loaded.n_ticks, loaded.settings(), progress=False)["theta"][0]
    busy = [subprocess.Popen([sys.executable, "-c", HOG]) for _ in range(hogs)]
    try:
        return [realtime_flight(lockstep, duration_s) for _ in range(n)]
    finally:
        for proc in busy:
            proc.kill()
            proc.wait()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--round-trips", type=int, default=2000)
    parser.add_argument("--realtime-flights", type=int, default=3, help="real-time flights (0: none)")
    parser.add_argument("--hogs", type=int, default=0, help="busy processes beside the real-time flights")
    args = parser.parse_args()
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    floor, floor_cpu = round_trips_per_second(args.round_trips)
    rtf, cpu_full, ticks_full, nodes_full = graph_flight()
    _, cpu_short, ticks_short, nodes_short = graph_flight(duration_s=0.25)
    rtf_pipelined, _, _, _ = graph_flight(command_delay_ticks=1)
    rtf_clock_every_tick, _, _, _ = graph_flight(plant_params=(f"clock_rate_hz:={RATE:g}",))
    graph_steps = rtf * RATE
    cpu_per_tick = (cpu_full - cpu_short) / (ticks_full - ticks_short)
    node_us = {n: (nodes_full[n] - nodes_short.get(n, 0.0)) / (ticks_full - ticks_short) * 1e6 for n in nodes_full}
    budget = (os.cpu_count() or 1) / (5 * RATE)
    print(f"(1) bare round trip   : {floor:8.0f} per s ({1e6 / floor:.0f} µs; {floor / RATE:.2f}x real time at 512 Hz; "
          f"{floor_cpu * 1e6:.0f} µs CPU, both processes)")
    print(f"(2) lockstep graph    : {graph_steps:8.0f} ticks per s (real-time factor {rtf:.2f})")
    print(f"    graph / floor     : {graph_steps / floor:.2f}")
    print(f"(2b) with the one-tick computation delay (plant pipelined): real-time factor {rtf_pipelined:.2f}, "
          f"graph / floor {rtf_pipelined * RATE / floor:.2f}")
    print(f"(3) graph CPU per tick: {cpu_per_tick * 1e6:8.0f} µs, all nodes ({cpu_full:.1f} s for {ticks_full} ticks, "
          f"{cpu_short:.1f} s for {ticks_short}); real-time factor 5 on {os.cpu_count()} cores allows "
          f"{budget * 1e6:.0f} µs")
    print("    by node           : " + ", ".join(f"{n} {us:.0f} µs" for n, us in sorted(node_us.items(),
                                                                                   key=lambda item: -item[1])))
    print(f"    a bare delivery   : {floor_cpu * 1e6 / 2:8.0f} µs CPU (half the round trip: one publish, one wake-up "
          "and take), the unit the graph's cost is made of")
    print(f"(2c) /clock at every tick (plant clock_rate_hz {RATE:g}) instead of every 8th: real-time factor "
          f"{rtf_clock_every_tick:.2f} against {rtf:.2f} ({rtf / rtf_clock_every_tick:.2f}x)")
    print(json.dumps({"metric": "round_trip_floor", "value": round(floor), "unit": "1/s"}))
    print(json.dumps({"metric": "round_trip_floor_cpu", "value": round(floor_cpu * 1e6), "unit": "us"}))
    print(json.dumps({"metric": "graph_real_time_factor", "value": rtf, "unit": "x", "target": 5}))
    print(json.dumps({"metric": "graph_real_time_factor_pipelined", "value": rtf_pipelined, "unit": "x",
                      "target": 5, "command_delay_ticks": 1}))
    print(json.dumps({"metric": "graph_cpu_per_tick", "value": round(cpu_per_tick * 1e6), "unit": "us",
                      "budget_at_rtf_5": round(budget * 1e6)}))
    print(json.dumps({"metric": "graph_vs_floor", "value": round(graph_steps / floor, 3), "unit": "ratio",
                      "target": 0.7}))
    print(json.dumps({"metric": "graph_cpu_per_tick_by_node", "unit": "us",
                      "value": {n: round(us) for n, us in sorted(node_us.items())}}))
    print(json.dumps({"metric": "clock_decimation_speedup", "unit": "x", "value": round(rtf / rtf_clock_every_tick, 3),
                      "clock_rate_hz": [RATE, 64]}))
    if args.realtime_flights:
        flights = realtime_flights(args.realtime_flights, args.hogs)
        print(f"(5) real time, {len(flights)} flights of the nominal step, {args.hogs} CPU hogs beside:")
        for i, f in enumerate(flights):
            print(f"    flight {i}: exit {f['code']}, {f['late_command_ticks']} of {f['steps']} ticks flew a late "
                  f"command (up to {f['most_ticks_late']} ticks late), {f['late_steps']} late plant steps, "
                  f"max |θ - θ_lockstep| {f['max_pitch_error_deg']:.3f}°; latency {f['histogram']} "
                  f"(max {f['latency_max_ms']:.1f} ms)")
        clean = sum(f["late_command_ticks"] == 0 for f in flights)
        print(json.dumps({"metric": "realtime_flights_without_late_commands", "value": clean, "of": len(flights),
                          "hogs": args.hogs, "target": len(flights)}))
        print(json.dumps({"metric": "realtime_max_pitch_error", "unit": "deg", "target": 0.5,
                          "value": round(max(f["max_pitch_error_deg"] for f in flights), 3)}))


if __name__ == "__main__":
    main()
