"""A node that is done exits, and promptly: flushing waits a bounded time and yields to a
stop request, and a middleware teardown that hangs does not keep the process alive.

Regression (CI, 2026-12-16): after a complete lockstep run the mocap node outlived the
graph's SIGINT and SIGTERM in its final flush/teardown, was killed (exit -9), and the
run counted as failed."""

from __future__ import annotations

import io
import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

# A reliable reader that never acknowledges: its process is stopped (SIGSTOP) once matched.
SILENT_READER = textwrap.dedent("""
    import rclpy
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import UInt64
    rclpy.init()
    node = Node("silent_reader")
    node.create_subscription(UInt64, "flush_probe", lambda m: None,
                             QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    print("subscribed", flush=True)
    while True:
        rclpy.spin_once(node, timeout_sec=0.1)
""")

# Publishes to the silent reader, then flushes (timeout given on the command line).
FLUSHER = textwrap.dedent("""
    import sys, time
    import rclpy
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import UInt64
    from flapping_sil.nodes import common
    rclpy.init()
    node = Node("flusher")
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    pubs = [node.create_publisher(UInt64, "flush_probe", qos) for _ in range(2)]
    while any(p.get_subscription_count() == 0 for p in pubs):
        time.sleep(0.05)
    print("matched", flush=True)
    sys.stdin.readline()                       # the reader is stopped now
    for p in pubs:
        p.publish(UInt64(data=1))
    start = time.monotonic()
    try:
        acked = common.flush(*pubs, timeout_s=float(sys.argv[1]))
    except KeyboardInterrupt:
        acked = "interrupted"
    print(f"flushed {acked} {time.monotonic() - start:.3f}", flush=True)
""")


@pytest.fixture
def silent_reader():
    reader = subprocess.Popen([sys.executable, "-c", SILENT_READER], stdout=subprocess.PIPE, text=True)
    assert reader.stdout.readline().strip() == "subscribed"
    yield reader
    reader.send_signal(signal.SIGCONT)
    reader.kill()
    reader.wait()


def _start_flusher(timeout_s: float, silent_reader: subprocess.Popen) -> subprocess.Popen:
    flusher = subprocess.Popen([sys.executable, "-c", FLUSHER, str(timeout_s)], stdin=subprocess.PIPE,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert flusher.stdout.readline().strip() == "matched"
    time.sleep(0.5)                            # the reader's acknowledgements of discovery are in
    silent_reader.send_signal(signal.SIGSTOP)
    flusher.stdin.write("go\n")
    flusher.stdin.flush()
    return flusher


def test_flush_gives_up_after_one_deadline_for_all_publishers(silent_reader) -> None:
    flusher = _start_flusher(2.0, silent_reader)
    out, err = flusher.communicate(timeout=30)
    acked, waited = out.split()[-2:]
    assert acked == "False", err
    # one deadline for both publishers: not 2 x 2 s (the old per-publisher wait); a loaded
    # machine adds to the slices, not a whole second deadline
    assert 2.0 <= float(waited) < 3.5, out


def test_a_stop_request_during_flush_is_not_held_up_by_the_middleware(silent_reader) -> None:
    flusher = _start_flusher(30.0, silent_reader)
    time.sleep(0.5)
    sent = time.monotonic()
    flusher.send_signal(signal.SIGINT)
    out, err = flusher.communicate(timeout=30)
    stopped_after = time.monotonic() - sent
    assert "flushed" in out, err
    assert float(out.split()[-1]) < 10.0, out   # far from the 30 s timeout
    assert stopped_after < 10.0, out


HANGING_TEARDOWN = textwrap.dedent("""
    import sys, time
    from rclpy.node import Node
    from flapping_sil.nodes import common

    class Done(Node):
        def __init__(self):
            super().__init__("done_node")
            self.finished = True
            self.exit_code = int(sys.argv[1])

        def destroy_node(self):
            print("tearing down", flush=True)
            time.sleep(60)                     # a middleware that never returns

    sys.exit(common.run_node(Done))
""")


@pytest.mark.parametrize("code", [0, 3])
def test_a_finished_node_exits_with_its_code_when_teardown_hangs(code: int) -> None:
    start = time.monotonic()
    done = subprocess.run([sys.executable, "-c", HANGING_TEARDOWN, str(code)], capture_output=True, text=True,
                          timeout=40, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    elapsed = time.monotonic() - start
    assert "tearing down" in done.stdout
    assert done.returncode == code, done.stderr
    assert "middleware teardown still running" in done.stderr
    from flapping_sil.nodes.common import TEARDOWN_LIMIT_S
    assert elapsed < TEARDOWN_LIMIT_S + 10, elapsed     # not the 60 s the teardown would take


LOCKED_TEARDOWN = textwrap.dedent("""
    import ctypes, sys
    from rclpy.node import Node
    from flapping_sil.nodes import common

    class Done(Node):
        def __init__(self):
            super().__init__("locked_node")
            self.finished = True
            self.exit_code = int(sys.argv[1])

        def destroy_node(self):
            print("tearing down", flush=True)
            ctypes.PyDLL(None).sleep(60)      # a C call that keeps the interpreter lock
""")


def test_a_teardown_that_holds_the_interpreter_lock_ends_and_says_where() -> None:
    """The Python timer cannot run while a C call holds the lock: faulthandler's thread
    prints where it hung and the alarm ends the node; the supervisor reads that exit as
    the success the node's work was (its failing codes keep the Python timer only)."""
    from flapping_sil.cli.graph import Proc
    from flapping_sil.topics import ABANDONED_TEARDOWN_EXIT

    start = time.monotonic()
    popen = subprocess.Popen([sys.executable, "-c", LOCKED_TEARDOWN + "sys.exit(common.run_node(Done))\n", "0"],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    out, err = popen.communicate(timeout=40)
    from flapping_sil.nodes.common import TEARDOWN_LIMIT_S
    assert time.monotonic() - start < TEARDOWN_LIMIT_S + 10
    assert "tearing down" in out
    assert popen.returncode == ABANDONED_TEARDOWN_EXIT, err
    assert "destroy_node" in err and "Thread" in err, err        # faulthandler's traceback
    log = io.StringIO()
    assert Proc("logger", popen, log=log).poll() == 0
    assert "teardown hung" in log.getvalue()


SLOW_CLOSE = textwrap.dedent("""
    import sys, time
    from rclpy.node import Node
    from flapping_sil.nodes import common

    class Recorder(Node):
        def __init__(self):
            super().__init__("slow_close")
            self.finished = True
            self.exit_code = 0

        def close_outputs(self):
            time.sleep(common.TEARDOWN_LIMIT_S + 1.0)    # a large bag being finished
            self.exit_code = 5                           # what closing found
            print("closed", flush=True)

    sys.exit(common.run_node(Recorder))
""")


def test_outputs_are_closed_however_long_it_takes_before_the_time_limited_teardown() -> None:
    done = subprocess.run([sys.executable, "-c", SLOW_CLOSE], capture_output=True, text=True, timeout=40)
    assert "closed" in done.stdout, done.stderr
    assert "middleware teardown still running" not in done.stderr
    assert done.returncode == 5, done.stderr          # the code closing set


SLOW_TEARDOWN = textwrap.dedent("""
    import sys, time
    from rclpy.node import Node
    from flapping_sil.nodes import common

    class Flying(Node):
        def __init__(self):
            super().__init__("flying")
            print("spinning", flush=True)

        def destroy_node(self):
            print("tearing down", flush=True)
            time.sleep(1.5)
            super().destroy_node()

    sys.exit(common.run_node(Flying))
""")


def test_a_second_sigint_during_teardown_is_no_traceback() -> None:
    """ros2 launch sends SIGINT, then another: the second must not break the teardown."""
    proc = subprocess.Popen([sys.executable, "-c", SLOW_TEARDOWN], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    assert proc.stdout.readline().strip() == "spinning"
    time.sleep(0.3)
    proc.send_signal(signal.SIGINT)
    assert proc.stdout.readline().strip() == "tearing down"
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    assert "Traceback" not in err, err


def test_a_stop_signal_during_a_start_failure_report_ends_it_quietly():
    """A node that cannot start reports it on /diagnostics, waiting up to a second for the
    readers; the graph stopping on that very failure shuts the context down meanwhile (seen
    in CI: a traceback from the graph query): the report ends without one."""
    import threading

    import rclpy

    from flapping_sil.nodes import common

    rclpy.init()
    stopper = threading.Timer(0.3 * common.FAILURE_REPORT_WAIT_S, rclpy.shutdown)   # while it waits for discovery
    stopper.start()
    try:
        common._report_start_failure("flapping-sil-mocap_node", "configuration error: a test")
    finally:
        stopper.join()
        if rclpy.ok():
            rclpy.shutdown()


def test_a_stop_inside_the_reports_graph_query_ends_it_quietly(monkeypatch):
    """The shutdown landing inside the wait's graph query (seen in CI: the publisher's
    handle destroyed under ``topic_name``, InvalidHandle, not an RCLError): no traceback."""
    import rclpy

    from flapping_sil.nodes import common

    real = common.matched_everyone
    calls = []

    def stop_then_query(node, publisher) -> bool:
        calls.append(1)
        rclpy.shutdown()
        return real(node, publisher)

    monkeypatch.setattr(common, "matched_everyone", stop_then_query)
    monkeypatch.setattr(common, "FAILURE_REPORT_WAIT_S", 0.3)      # soon at the matching check
    rclpy.init()
    try:
        common._report_start_failure("flapping-sil-mocap_node", "configuration error: a test")
    finally:
        if rclpy.ok():
            rclpy.shutdown()
    assert calls


CRASHING_NODE = textwrap.dedent("""
    import ctypes, sys
    from rclpy.node import Node
    from flapping_sil.nodes import common

    class Crashing(Node):
        def __init__(self):
            super().__init__("crashing_node")
            ctypes.string_at(0)                # a fault in compiled code

    sys.exit(common.run_node(Crashing))
""")


def test_a_node_that_crashes_in_compiled_code_says_where():
    done = subprocess.run([sys.executable, "-c", CRASHING_NODE], capture_output=True, text=True, timeout=60)
    assert done.returncode == -signal.SIGSEGV
    assert "Segmentation fault" in done.stderr and "__init__" in done.stderr, done.stderr
