"""Schema text and type hashes: rosbag2's ros2msg layout, checked against rosbags and rclpy."""

from __future__ import annotations

import pytest
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from nbvs_ros.bag import BagError, message_definition, type_hash
from nbvs_ros.bag.schema import SEPARATOR, interface_file

NBVS_TYPES = [
    "SignalBlock",
    "Waveform",
    "PronySeries",
    "IterationReport",
    "ComplianceSpectrum",
    "RigParameters",
    "TrajectorySpec",
]


def test_signal_block_definition_layout() -> None:
    text = message_definition("nbvs_msgs/msg/SignalBlock")
    own = interface_file("nbvs_msgs/msg/SignalBlock", "msg").read_text()
    header = interface_file("std_msgs/msg/Header", "msg").read_text()
    time = interface_file("builtin_interfaces/msg/Time", "msg").read_text()
    assert text == (
        own
        + f"\n{SEPARATOR}\nMSG: std_msgs/Header\n"
        + header
        + f"\n{SEPARATOR}\nMSG: builtin_interfaces/Time\n"
        + time
    )
    assert len(SEPARATOR) == 80 and set(SEPARATOR) == {"="}


def test_definition_without_dependencies_is_the_msg_file() -> None:
    assert (
        message_definition("std_msgs/msg/String")
        == interface_file("std_msgs/msg/String", "msg").read_text()
    )


@pytest.mark.parametrize("name", NBVS_TYPES)
def test_rosbags_parses_definition_and_gets_the_same_hash(name: str) -> None:
    """rosbags builds the types from our schema text alone; its RIHS01 equals rosidl's."""
    full = f"nbvs_msgs/msg/{name}"
    store = get_typestore(Stores.EMPTY)
    text = message_definition(full)
    parts = text.split(f"\n{SEPARATOR}\n")
    store.register(get_types_from_msg(parts[0], full))
    for part in parts[1:]:
        head, _, body = part.partition("\n")
        dep = head.removeprefix("MSG: ")
        pkg, typ = dep.split("/")
        store.register(get_types_from_msg(body, f"{pkg}/msg/{typ}"))
    assert store.hash_rihs01(full) == type_hash(full)
    assert type_hash(full).startswith("RIHS01_") and len(type_hash(full)) == 7 + 64


def test_short_and_long_type_names_agree() -> None:
    assert type_hash("std_msgs/String") == type_hash("std_msgs/msg/String")


@pytest.mark.parametrize("bad", ["nope_msgs/msg/Nothing", "not a type", "std_msgs/msg/Nope"])
def test_unknown_type_is_one_line_bag_error(bad: str) -> None:
    with pytest.raises(BagError) as info:
        message_definition(bad)
    assert "\n" not in str(info.value)


@pytest.mark.ros
def test_type_hash_equals_what_rclpy_reports(ros_context) -> None:
    import rclpy
    from nbvs_msgs.msg import PronySeries, SignalBlock
    from std_msgs.msg import String

    node = rclpy.create_node("hash_probe", context=ros_context)
    try:
        for cls, full in (
            (SignalBlock, "nbvs_msgs/msg/SignalBlock"),
            (PronySeries, "nbvs_msgs/msg/PronySeries"),
            (String, "std_msgs/msg/String"),
        ):
            topic = f"/hash_probe/{cls.__name__}"
            node.create_publisher(cls, topic, 10)
            infos = node.get_publishers_info_by_topic(topic)
            assert infos, topic
            th = infos[0].topic_type_hash
            assert f"RIHS{th.version:02d}_{th.value.hex()}" == str(th) == type_hash(full)
    finally:
        node.destroy_node()


@pytest.mark.parametrize(
    "full",
    [
        "nbvs_msgs/action/LearnTrajectory_FeedbackMessage",
        "nbvs_msgs/action/ExecuteWaveform_FeedbackMessage",
        "action_msgs/msg/GoalStatusArray",
    ],
)
def test_action_topic_types_parse_in_rosbags_with_rosidls_hash(full: str) -> None:
    """Action feedback/status topics: schema text from the .action file, hash from its JSON."""
    store = get_typestore(Stores.EMPTY)
    parts = message_definition(full).split(f"\n{SEPARATOR}\n")
    store.register(get_types_from_msg(parts[0], full))
    for part in parts[1:]:
        head, _, body = part.partition("\n")
        name = head.removeprefix("MSG: ").split("/")
        dep = "/".join(name) if len(name) == 3 else f"{name[0]}/msg/{name[1]}"
        store.register(get_types_from_msg(body, dep))
    assert store.hash_rihs01(full) == type_hash(full)


@pytest.mark.ros
def test_action_feedback_class_and_hash_match_rclpy(ros_context) -> None:
    import rclpy

    from nbvs_ros.bag.cdr import message_class

    full = "nbvs_msgs/action/LearnTrajectory_FeedbackMessage"
    cls = message_class(full)
    node = rclpy.create_node("action_hash_probe", context=ros_context)
    try:
        node.create_publisher(cls, "/action_hash_probe/feedback", 10)
        (info,) = node.get_publishers_info_by_topic("/action_hash_probe/feedback")
        assert info.topic_type == full
        assert str(info.topic_type_hash) == type_hash(full)
    finally:
        node.destroy_node()
