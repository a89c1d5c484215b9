"""``flapping-sil record``: record topics of any running graph to a rosbag2 (MCAP) bag,
like ``ros2 bag record``.

Runs the logger node in this process, standalone (no scenario): it records until SIGINT
or SIGTERM, closes the bag valid, and prints how many messages each topic got.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Sequence, TextIO


def record(out: Path, topics: Sequence[str] = (), regex: str = "", exclude: str = "", compression: str = "none",
           max_bag_size: int = 0, max_bag_duration_s: float = 0.0, stream: TextIO = sys.stdout,
           namespace: str = "/") -> int:
    """Record until stopped; returns the exit status (0, 2 for bad arguments, 4 if the bag failed).
    ``namespace``: the logger's, where the SIL topics and relative names resolve."""
    if out.exists():
        print(f"flapping-sil record: {out} exists; choose a new bag folder (a bag is never overwritten)",
              file=sys.stderr)
        return 2
    from rclpy.parameter import Parameter

    from flapping_sil.nodes.common import run_node
    from flapping_sil.nodes.logger_node import LoggerNode

    overrides = [Parameter("bag", value=str(out)), Parameter("regex", value=regex),
                 Parameter("exclude", value=exclude), Parameter("compression", value=compression),
                 Parameter("max_bag_size", value=int(max_bag_size)),
                 Parameter("max_bag_duration_s", value=float(max_bag_duration_s))]
    if topics:
        overrides.append(Parameter("topics", value=list(topics)))
    nodes: list[LoggerNode] = []

    def factory() -> LoggerNode:
        nodes.append(LoggerNode(parameter_overrides=overrides, namespace=namespace))
        return nodes[-1]

    code = run_node(factory)
    if nodes:
        counts = nodes[0].in_bag
        width = max((len(t) for t in counts), default=0)
        state = "left unfinished" if code else "closed"
        stream.write(f"{out}: {sum(counts.values())} messages on {len(counts)} topics, bag {state}\n")
        for topic, n in counts.items():
            stream.write(f"  {topic:<{width}}  {n}\n")
        stream.flush()
    return code
