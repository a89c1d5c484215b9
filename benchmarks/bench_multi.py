"""Multi-robot speed: what one shared clock costs.

Flies the nominal 30° step (``--duration`` s, no bag) through the lockstep graph
1. one robot alone (its plant owns /clock), the reference;
2. two robots in one simulation (``run --robot``: plants arbitrated, the clock node's /clock);
3. two robots as two independent simulations at once (``run --namespace``, one clock each),
   the same work without the shared clock: (2) against (3) is the arbitration's own cost;
and prints each robot's ticks per wall second from its plant's report (the median over
``--repeats`` flights), then one JSON line per figure.
Usage: python benchmarks/bench_multi.py [--duration 3] [--repeats 3]
"""

from __future__ import annotations

import argparse
import io
import json
import os
import re
import statistics
import tempfile
import threading
from pathlib import Path

from flapping_sil.cli.graph import run_graph, run_simulation
from flapping_sil.cli.simulation import Robot
from flapping_sil.paths import config_dir

REPORT = re.compile(r"\[(?:(\w+)/)?plant\] .*run complete: (\d+) ticks, [0-9.]+ s simulated in ([0-9.]+) s")


def _scenario(folder: Path, duration_s: float) -> Path:
    nominal = config_dir() / "scenarios" / "step_30_nominal.yaml"
    text = nominal.read_text().replace("duration_s: 5.0", f"duration_s: {duration_s}")
    for sub in ("nimble", "autopilot"):
        text = text.replace(f"params: {sub}/", f"params: {nominal.parent.parent / sub}/")
    path = folder / nominal.name
    path.write_text(text)
    return path


def _rates(text: str, expected: int) -> list[float]:
    """Ticks per wall second of every plant that completed."""
    rates = [int(ticks) / float(wall) for _, ticks, wall in REPORT.findall(text)]
    if len(rates) != expected:
        raise SystemExit(f"a flight failed:\n{text[-3000:]}")
    return rates


def solo(scenario: Path) -> float:
    log = io.StringIO()
    if run_graph(scenario, 0, log=log) != 0:
        raise SystemExit(f"the flight failed:\n{log.getvalue()[-3000:]}")
    return _rates(log.getvalue(), 1)[0]


def arbitrated(scenario: Path) -> float:
    log = io.StringIO()
    code = run_simulation([Robot("/nimble1", scenario, 0), Robot("/nimble2", scenario, 1)], log=log)
    if code != 0:
        raise SystemExit(f"the simulation failed ({code}):\n{log.getvalue()[-3000:]}")
    return min(_rates(log.getvalue(), 2))        # one clock: the simulation goes as its slowest robot


def independent(scenario: Path) -> float:
    logs = {ns: io.StringIO() for ns in ("/nimble1", "/nimble2")}
    codes: dict[str, int] = {}
    threads = [threading.Thread(target=lambda ns=ns: codes.update({ns: run_graph(
        scenario, i, log=logs[ns], namespace=ns)})) for i, ns in enumerate(logs)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    if any(codes.values()):
        raise SystemExit(f"a run failed: {codes}")
    return min(_rates(log.getvalue(), 1)[0] for log in logs.values())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=3.0, help="flight length [s]")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    results: dict[str, list[float]] = {"solo": [], "arbitrated": [], "independent": []}
    with tempfile.TemporaryDirectory() as tmp:
        scenario = _scenario(Path(tmp), args.duration)
        for _ in range(args.repeats):          # interleaved, so the machine's drift hits all three alike
            results["solo"].append(solo(scenario))
            results["arbitrated"].append(arbitrated(scenario))
            results["independent"].append(independent(scenario))
    median = {k: statistics.median(v) for k, v in results.items()}
    print(f"(1) one robot alone                     : {median['solo']:6.0f} ticks/s  "
          f"(runs: {', '.join(f'{r:.0f}' for r in results['solo'])})")
    print(f"(2) two robots, one simulation (clock)  : {median['arbitrated']:6.0f} ticks/s per robot  "
          f"(runs: {', '.join(f'{r:.0f}' for r in results['arbitrated'])}); "
          f"{2 * median['arbitrated']:.0f} robot-ticks/s")
    print(f"(3) two robots, two simulations at once : {median['independent']:6.0f} ticks/s per robot  "
          f"(runs: {', '.join(f'{r:.0f}' for r in results['independent'])})")
    print(f"    (2) / (1) = {median['arbitrated'] / median['solo']:.2f}, "
          f"(2) / (3) = {median['arbitrated'] / median['independent']:.2f} (the shared clock's own cost)")
    for name, value in median.items():
        print(json.dumps({"metric": f"multi_robot_{name}_ticks_per_s", "value": round(value), "unit": "1/s",
                          "duration_s": args.duration, "repeats": args.repeats}))


if __name__ == "__main__":
    main()
