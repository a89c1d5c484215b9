"""The custom interfaces of msg/, as installed by `pip install` (setup.py -> CMake/rosidl):
Python classes, CDR round trips, constants, the installed type description and a
publish/subscribe between two processes over real DDS."""

from __future__ import annotations

import importlib.metadata
import json
import os
import re
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TYPES = ("ActuatorCommand", "PilotSetpoint", "AutopilotStatus", "ActuatorControls", "FaultEvent")
RIHS01 = re.compile(r"^RIHS01_[0-9a-f]{64}$")
TIMEOUT_S = 30.0  # discovery takes 1-3 s here; generous for a loaded 2-core CI machine


def _installed_share() -> Path | None:
    """The installed share/flapping_sil: of the ament prefix that has it (a colcon install
    space, sourced) or else of this interpreter's environment (pip); None where
    flapping_sil was never installed."""
    try:
        importlib.metadata.distribution("flapping_sil")
    except importlib.metadata.PackageNotFoundError:
        return None
    if os.environ.get("AMENT_PREFIX_PATH"):
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
        try:
            return Path(get_package_share_directory("flapping_sil"))
        except PackageNotFoundError:
            pass
    return Path(sys.prefix) / "share" / "flapping_sil"


# Running the source tree through PYTHONPATH in an environment where flapping_sil was never
# installed: nothing built the interfaces there. Where it is installed (make test, CI) every
# test below must pass.
SHARE = _installed_share()
pytestmark = pytest.mark.skipif(
    SHARE is None, reason="flapping_sil is not installed in this environment (run `make`), "
                          "so its interfaces were not built")


def _filled(msgs):
    """One message of each type with every field away from its default."""
    cmd = msgs.ActuatorCommand(dihedral=0.25, frequency_left=15.5, frequency_right=16.25,
                               tick=2**64 - 1)
    cmd.header.stamp.sec, cmd.header.stamp.nanosec = 12, 345_678_901
    cmd.header.frame_id = "base_link"
    sp = msgs.PilotSetpoint(mode=msgs.PilotSetpoint.MODE_OPEN_LOOP, pitch=-0.5, dihedral=0.125,
                            frequency=14.0, tick=42)
    sp.header.frame_id = "base_link"
    st = msgs.AutopilotStatus(tick=7, pitch_setpoint=0.5236, pitch_ref=0.4, rate_ref=1.5,
                              accel_ref=-3.25, pitch_measured=0.39, rate_measured=1.4,
                              command_raw=0.3, command_filtered=0.28, saturated=True,
                              attitude_source="estimator")
    controls = msgs.ActuatorControls(tick=3, controls=[0.0143, 0.0151, 1e-300, -0.0],
                                     names=["t_R1", "t_R2", "t_R3", "t_R4"])
    controls.header.frame_id = "base_link"
    return cmd, sp, st, controls


def test_types_import_from_flapping_sil_msg_next_to_our_modules():
    import flapping_sil
    import flapping_sil.engine  # noqa: F401  (our own modules stay importable)
    from flapping_sil import msg

    for name in TYPES:
        cls = getattr(msg, name)
        assert cls.__module__.startswith("flapping_sil.msg._")
    # Our __init__.py, not the generator's empty one.
    assert flapping_sil.__version__
    assert Path(msg.__file__).parent.parent == Path(flapping_sil.__file__).parent


def test_fields_and_constants():
    from flapping_sil.msg import ActuatorCommand, AutopilotStatus, PilotSetpoint

    assert PilotSetpoint.MODE_CLOSED_LOOP == 0
    assert PilotSetpoint.MODE_OPEN_LOOP == 1
    assert PilotSetpoint().mode == PilotSetpoint.MODE_CLOSED_LOOP
    assert ActuatorCommand.get_fields_and_field_types() == {
        "header": "std_msgs/Header", "dihedral": "double", "frequency_left": "double",
        "frequency_right": "double", "tick": "uint64"}
    assert PilotSetpoint.get_fields_and_field_types() == {
        "header": "std_msgs/Header", "mode": "uint8", "pitch": "double", "dihedral": "double",
        "frequency": "double", "tick": "uint64"}
    assert AutopilotStatus.get_fields_and_field_types() == {
        "header": "std_msgs/Header", "tick": "uint64", "pitch_setpoint": "double",
        "pitch_ref": "double", "rate_ref": "double", "accel_ref": "double",
        "pitch_measured": "double", "rate_measured": "double", "command_raw": "double",
        "command_filtered": "double", "saturated": "boolean", "attitude_source": "string"}


def test_serialization_round_trip():
    from rclpy.serialization import deserialize_message, serialize_message

    from flapping_sil import msg as msgs

    for original in _filled(msgs):
        data = serialize_message(original)
        assert isinstance(data, bytes) and len(data) > 0
        copy = deserialize_message(data, type(original))
        assert copy == original
        assert copy is not original
    cmd = deserialize_message(serialize_message(_filled(msgs)[0]), msgs.ActuatorCommand)
    assert cmd.tick == 2**64 - 1 and cmd.header.stamp.nanosec == 345_678_901


def test_installed_interface_files_and_type_hash():
    for name in TYPES:
        assert (SHARE / "msg" / f"{name}.msg").read_text() == (ROOT / "msg" / f"{name}.msg").read_text()
        assert (SHARE / "msg" / f"{name}.idl").is_file()
    description = json.loads((SHARE / "msg" / "ActuatorCommand.json").read_text())
    hashes = {h["type_name"]: h["hash_string"] for h in description["type_hashes"]}
    assert RIHS01.match(hashes["flapping_sil/msg/ActuatorCommand"])
    assert set(hashes) >= {"std_msgs/msg/Header", "builtin_interfaces/msg/Time"}
    fields = [f["name"] for f in description["type_description_msg"]["type_description"]["fields"]]
    assert fields == ["header", "dihedral", "frequency_left", "frequency_right", "tick"]
    index = SHARE.parent / "ament_index" / "resource_index"
    assert (index / "packages" / "flapping_sil").is_file()
    assert "msg/ActuatorCommand.msg" in (index / "rosidl_interfaces" / "flapping_sil").read_text()
    # The config still installs where it did.
    assert (SHARE / "config" / "scenarios").is_dir()


PUBLISHER = textwrap.dedent("""
    import sys
    import threading
    import rclpy
    from rclpy.duration import Duration
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from flapping_sil.msg import ActuatorCommand

    topic, count, timeout = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
    rclpy.init()
    node = rclpy.create_node("test_msgs_publisher")
    pub = node.create_publisher(
        ActuatorCommand, topic, QoSProfile(depth=count, reliability=ReliabilityPolicy.RELIABLE))
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    deadline = node.get_clock().now() + Duration(seconds=timeout)
    while pub.get_subscription_count() == 0:
        if node.get_clock().now() > deadline:
            print("no subscriber matched", file=sys.stderr)
            sys.exit(3)
        executor.spin_once(timeout_sec=0.05)
    for k in range(count):
        cmd = ActuatorCommand(dihedral=0.01 * k, frequency_left=15.0 + k, frequency_right=16.0 + k,
                              tick=k)
        cmd.header.frame_id = "base_link"
        cmd.header.stamp.sec = k
        pub.publish(cmd)
    if not pub.wait_for_all_acked(Duration(seconds=timeout)):
        print("not acknowledged", file=sys.stderr)
        sys.exit(4)
    print("published", flush=True)
    # Stay on the graph, serving our type-description service, until the test closes stdin.
    closed = threading.Event()
    threading.Thread(target=lambda: (sys.stdin.read(), closed.set()), daemon=True).start()
    while not closed.is_set():
        executor.spin_once(timeout_sec=0.05)
    executor.shutdown()
    node.destroy_node()
    rclpy.shutdown()
""")


def test_publish_subscribe_between_two_processes(tmp_path):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from flapping_sil.msg import ActuatorCommand

    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert os.environ.get("ROS_DOMAIN_ID")  # test/conftest.py: this session's own domain
    count = 20
    topic = f"/test_msgs/actuator_cmd_{os.getpid()}"
    script = tmp_path / "publisher.py"
    script.write_text(PUBLISHER)

    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("test_msgs_subscriber", context=context)
    received: list = []
    done = threading.Event()

    def on_message(message):
        received.append(message)
        if len(received) >= count:
            done.set()

    sub = node.create_subscription(
        ActuatorCommand, topic, on_message,
        QoSProfile(depth=count, reliability=ReliabilityPolicy.RELIABLE))
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    stop = threading.Event()

    def spin():
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)

    spinner = threading.Thread(target=spin, name="test_msgs_spin", daemon=True)
    spinner.start()
    proc = subprocess.Popen([sys.executable, str(script), topic, str(count), str(TIMEOUT_S)],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=dict(os.environ))
    try:
        deadline = time.monotonic() + TIMEOUT_S
        while sub.get_publisher_count() == 0:
            assert proc.poll() is None, proc.communicate()[1]
            assert time.monotonic() < deadline, "the publisher process never matched"
            time.sleep(0.02)
        assert done.wait(TIMEOUT_S), f"received {len(received)} of {count}"

        # The type the other process advertises is ours, with the installed hash.
        infos = node.get_publishers_info_by_topic(topic)
        assert [i.topic_type for i in infos] == ["flapping_sil/msg/ActuatorCommand"]
        description = json.loads((SHARE / "msg" / "ActuatorCommand.json").read_text())
        expected = {h["type_name"]: h["hash_string"]
                    for h in description["type_hashes"]}["flapping_sil/msg/ActuatorCommand"]
        assert str(infos[0].topic_type_hash) == expected

        # The publisher's type-description service describes the type from the installed
        # type support (what `ros2 interface` / rosbag2 readers ask for).
        from type_description_interfaces.srv import GetTypeDescription
        client = node.create_client(GetTypeDescription,
                                    "/test_msgs_publisher/get_type_description")
        assert client.wait_for_service(timeout_sec=TIMEOUT_S)
        answered = threading.Event()
        future = client.call_async(GetTypeDescription.Request(
            type_name="flapping_sil/msg/ActuatorCommand", type_hash=expected,
            include_type_sources=True))
        future.add_done_callback(lambda _: answered.set())
        assert answered.wait(TIMEOUT_S), "no answer from the type-description service"
        answer = future.result()
        assert answer.successful, answer.failure_reason
        described = answer.type_description.type_description
        assert described.type_name == "flapping_sil/msg/ActuatorCommand"
        assert [f.name for f in described.fields] == [
            "header", "dihedral", "frequency_left", "frequency_right", "tick"]
        sources = {s.type_name: s for s in answer.type_sources}
        assert "float64 frequency_left" in sources["flapping_sil/msg/ActuatorCommand"].raw_file_contents

        out, err = proc.communicate(input="", timeout=TIMEOUT_S)
        assert proc.returncode == 0, err
        assert "published" in out
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        # Stop and join the spin thread before shutting rclpy down (or the process aborts).
        stop.set()
        spinner.join(timeout=5.0)
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)

    assert not spinner.is_alive()
    assert [m.tick for m in received] == list(range(count))
    for k, m in enumerate(received):
        assert m.dihedral == 0.01 * k  # float64 end to end: exact
        assert (m.frequency_left, m.frequency_right) == (15.0 + k, 16.0 + k)
        assert (m.header.frame_id, m.header.stamp.sec) == ("base_link", k)


# ---------------------------------------------------------------- tf2_msgs (interfaces/tf2_msgs)
def test_tf2_msgs_stand_in_imports_and_round_trips():
    """The whole generated package is installed (the ROS 2 wheels have no tf2_msgs): its
    __init__, msg/ and type support, so rclpy can publish it."""
    import tf2_msgs
    from geometry_msgs.msg import TransformStamped
    from rclpy.serialization import deserialize_message, serialize_message
    from tf2_msgs.msg import TFMessage

    site = Path(tf2_msgs.__file__).parent
    assert sorted(p.name for p in site.glob("tf2_msgs_s__rosidl_typesupport_*.so")) == [
        f"tf2_msgs_s__rosidl_typesupport_{ts}.so" for ts in ("c", "fastrtps_c", "introspection_c")]
    assert TFMessage.get_fields_and_field_types() == {"transforms": "sequence<geometry_msgs/TransformStamped>"}
    t = TransformStamped(child_frame_id="nimble1/base_link")
    t.header.frame_id, t.header.stamp.sec = "nimble1/odom", 3
    t.transform.translation.z, t.transform.rotation.y = 1.5, 0.25
    copy = deserialize_message(serialize_message(TFMessage(transforms=[t, TransformStamped()])), TFMessage)
    assert copy.transforms[0] == t and copy.transforms[1].transform.rotation.w == 1.0


def test_tf2_msgs_type_hash_is_the_official_one():
    """Defined as upstream (geometry_msgs/TransformStamped[] transforms): the RIHS01 hash that
    rosbags' own Kilted typestore holds for tf2_msgs/msg/TFMessage, so tools that check
    type hashes (rosbag2, rosbags, ros2 topic) take our /tf as the real one."""
    from rosbags.typesys import Stores, get_typestore

    share = SHARE.parent / "tf2_msgs"
    assert (share / "msg" / "TFMessage.msg").read_text() == "geometry_msgs/TransformStamped[] transforms\n"
    assert (share / "msg" / "TFMessage.msg").read_text() == (ROOT / "interfaces" / "tf2_msgs" / "msg" /
                                                             "TFMessage.msg").read_text()
    description = json.loads((share / "msg" / "TFMessage.json").read_text())
    hashes = {h["type_name"]: h["hash_string"] for h in description["type_hashes"]}
    official = get_typestore(Stores.ROS2_KILTED)
    for name in ("tf2_msgs/msg/TFMessage", "geometry_msgs/msg/TransformStamped"):
        assert hashes[name] == official.hash_rihs01(name), name
    index = SHARE.parent / "ament_index" / "resource_index"
    assert (index / "packages" / "tf2_msgs").is_file()
    assert (index / "rosidl_interfaces" / "tf2_msgs").read_text().split() == ["msg/TFMessage.idl", "msg/TFMessage.msg"]


def test_make_reinstalls_when_an_interface_source_changes():
    """`make`'s install rule depends on every file the interface builds read, tf2_msgs'
    included (make -W: as if that file had just changed, nothing touched)."""
    import shutil

    if shutil.which("make") is None or not (ROOT / ".venv" / "bin" / ".installed").is_file():
        pytest.skip("this checkout's .venv was not made by `make`")

    def reinstalls(changed: str) -> bool:
        out = subprocess.run(["make", "-n", "-W", changed, ".venv/bin/.installed"], cwd=ROOT,
                             capture_output=True, text=True, check=True).stdout
        return "pip install --quiet --no-deps --no-build-isolation -e ." in out

    if reinstalls("README.md"):
        pytest.skip("the venv is out of date already (a requirement or interface file is newer)")
    for changed in ("interfaces/tf2_msgs/msg/TFMessage.msg", "interfaces/tf2_msgs/CMakeLists.txt",
                    "interfaces/tf2_msgs/package.xml", "cmake/wheel_python_includes.cmake", "msg/ActuatorCommand.msg",
                    "CMakeLists.txt", "setup.py"):
        assert reinstalls(changed), changed


def test_tf2_msgs_stand_in_refuses_to_shadow_an_installed_tf2_msgs(tmp_path):
    """Built by colcon over a ROS 2 install that has tf2_msgs, the stand-in (TFMessage only)
    would hide the installed package's other interfaces: CMake stops at once, saying why."""
    import shutil

    cmake = shutil.which("cmake")
    if cmake is None:
        pytest.skip("no cmake on PATH")
    underlay = tmp_path / "opt_ros"
    (underlay / "share" / "tf2_msgs" / "msg").mkdir(parents=True)
    (underlay / "share" / "tf2_msgs" / "msg" / "TF2Error.msg").write_text("uint8 NO_ERROR=0\n")
    env = {**os.environ, "AMENT_PREFIX_PATH": f"{underlay}:{sys.prefix}", "CMAKE_PREFIX_PATH": sys.prefix}
    proc = subprocess.run([cmake, "-S", str(ROOT / "interfaces" / "tf2_msgs"), "-B", str(tmp_path / "build")],
                          capture_output=True, text=True, env=env, timeout=120)
    said = " ".join(proc.stderr.split())                     # CMake wraps its messages
    assert proc.returncode != 0
    assert f"tf2_msgs is already installed in {underlay}: use that one" in said and "shadow" in said, said
