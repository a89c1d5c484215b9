"""``flapping-sil simulate`` and ``wingbeat-compare`` for the wingbeat-resolved robots (the
four-bar robot, the RoboBee): the scenario's closed loop, its metrics, its bag, and a
recorded bag against it."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from flapping_sil.engine.wingbeat_run import BODY_STATES, load_wingbeat_run

BODY_NAMES = ("x", "y", "z", "qw", "qx", "qy", "qz", "u", "v", "w", "p", "q", "r")
assert len(BODY_NAMES) == BODY_STATES


def simulate_scenario(path: Path, out: Path | None, bags: Path | None) -> int:
    """The robot's batch closed loop, its metrics, the sections (body states) and commands
    as CSV, and with ``bags`` the flight as the graph records it (checked against the batch)."""
    from flapping_sil.bags.wingbeat import compare_flights, export_flight

    run = load_wingbeat_run(path)
    out = Path("out") / run.name if out is None else out
    out.mkdir(parents=True, exist_ok=True)
    flight = run.fly_batch()
    body = flight.sections[:, run.body_index:run.body_index + BODY_STATES]
    np.savetxt(out / "sections.csv", np.column_stack([np.arange(len(body)), body]), delimiter=",",
               header="wingbeat," + ",".join(BODY_NAMES), comments="")
    np.savetxt(out / "commands.csv", flight.inputs, delimiter=",", header=",".join(run.input_names), comments="")
    print(f"{run.name} ({run.robot}): {run.describe(flight)}")
    written = [out / "sections.csv", out / "commands.csv"]
    if bags is not None:
        exported = export_flight(run, bags / run.name)
        same = compare_flights(flight, exported, run.body_index, run.body_index)
        print(f"bag {bags / run.name}: the graph's parts flew it {'bit for bit alike' if same.identical else 'differently'}")
        written.append(bags / run.name)
    print("wrote " + ", ".join(str(p) for p in written))
    return 0


def compare_bag(bag: Path, scenario: Path, namespace: str) -> int:
    """A recorded flight against its scenario flown in the robot's batch loop; exit 1 when
    they differ or the bag holds fewer wingbeats."""
    from flapping_sil.bags.wingbeat import compare_flights, read_flight
    from flapping_sil.engine.wingbeat_run import WingbeatFlight

    run = load_wingbeat_run(scenario)
    recorded = read_flight(bag, run.input_names, namespace)
    batch = run.fly_batch()
    diff = compare_flights(recorded, batch, 0, run.body_index)
    as_state = WingbeatFlight(np.array([run.state_of_body(b) for b in recorded.sections]), recorded.inputs)
    print(f"recorded: {run.describe(as_state)}")
    print(f"batch:    {run.describe(batch)}")
    print(f"{diff.wingbeats} wingbeats compared: largest body-state difference {diff.max_state_difference:.3g}, "
          f"largest command difference {diff.max_input_difference:.3g}: "
          + ("identical, bit for bit" if diff.identical else "they differ"))
    if len(recorded.inputs) != run.wingbeats:
        print(f"the bag holds {len(recorded.inputs)} of the scenario's {run.wingbeats} wingbeats")
    return 0 if diff.identical and len(recorded.inputs) == run.wingbeats else 1
