"""Several robots in one simulation (separate processes, real DDS): the clock node and arbitrated plants."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy")


ROOT = Path(__file__).resolve().parents[1]


def scenario(tmp_path: Path, name: str, duration: float, command_delay_ticks: int = 0) -> Path:
    """The nominal step, ``duration`` long, as ``name``.yaml (distinct files tell the robots' processes apart)."""
    text = (ROOT / "config" / "scenarios" / "step_30_nominal.yaml").read_text()
    assert "  substeps: 1\n" in text
    text = (text.replace("duration_s: 5.0", f"duration_s: {duration}")
            .replace("  substeps: 1\n", f"  substeps: 1\n  command_delay_ticks: {command_delay_ticks}\n")
            .replace("  params: nimble/", f"  params: {ROOT}/config/nimble/")
            .replace("  params: autopilot/", f"  params: {ROOT}/config/autopilot/"))
    path = tmp_path / f"{name}.yaml"
    path.write_text(text)
    return path


def _node(module: str, *args: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", module, "--ros-args", *args], capture_output=True, text=True,
                          timeout=timeout)


def test_the_clock_node_names_robots_that_never_came_and_refuses_a_bad_list():
    done = _node("flapping_sil.nodes.clock_node", "-p", "robots:=[/ghost1,ghost2]", "-p", "startup_timeout_s:=1.0")
    assert done.returncode == 3, done.stderr
    assert "no tick from robot /ghost1, /ghost2 in 1." in done.stderr and "Traceback" not in done.stderr
    for args, expect in ((["-p", "robots:=[/1x]"], "must not have a token that starts with a number"),
                         (["-p", "robots:=[/a,/a]"], "robot /a is listed twice"),
                         ([], "robots: parameter not set")):
        done = _node("flapping_sil.nodes.clock_node", *args)
        assert done.returncode == 2 and expect in done.stderr, done.stderr
        assert done.stderr.count("configuration error") == 1 and "Traceback" not in done.stderr


def test_an_arbitrated_plant_needs_lockstep(tmp_path):
    done = _node("flapping_sil.nodes.plant_node", "-p", f"scenario:={scenario(tmp_path, 'a', 1.0)}",
                 "-p", "mode:=realtime", "-p", "arbitrated:=true")
    assert done.returncode == 2 and "arbitrated: a shared clock needs mode lockstep" in done.stderr, done.stderr
