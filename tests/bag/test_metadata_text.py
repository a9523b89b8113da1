"""metadata.yaml text with its topic entries dumped once (``MetadataText``, the bag writer's
rewrites) is the text PyYAML makes of the whole mapping (``dump_yaml``), byte for byte.

Truth: ``dump_yaml({ROOT_KEY: info})`` of the same mapping, and ``yaml.safe_load`` of the text.
"""

from __future__ import annotations

import yaml

from nbvs_ros.bag.metadata import ROOT_KEY, MetadataText, bag_info, dump_yaml, topic_entry


def _qos(depth: int, durability: str = "volatile") -> list[dict]:
    return [
        {
            "history": "keep_last",
            "depth": depth,
            "reliability": "reliable",
            "durability": durability,
            "deadline": {"sec": 0, "nsec": 0},
            "lifespan": {"sec": 9223372036, "nsec": 854775807},
            "liveliness": "automatic",
            "liveliness_lease_duration": {"sec": 0, "nsec": 0},
            "avoid_ros_namespace_conventions": False,
        }
    ]


#: custom_data values a reader could take for something else (YAML 1.1 and 1.2 scalars).
ODD = {
    "nbvs.accepted_counts": '{"/nbvs/force":12,"/a":0}',
    "nbvs.updated_ns": "1797950717487619422",
    "sample": "1e3",
    "y": "n",
    "multi": "line one\nline two: - x",
    "unicode": "µm · Pa",
    "empty": "",
}


def _info(counts: list[int], custom: dict[str, str], shared_qos: bool = False) -> dict:
    qos = _qos(10)
    topics = [
        topic_entry(
            f"/nbvs/t{i}",
            "nbvs_msgs/msg/SignalBlock" if i % 2 else "std_msgs/msg/String",
            qos if shared_qos else _qos(10 + i, "transient_local" if i == 1 else "volatile"),
            f"RIHS01_{i:064x}",
            c,
        )
        for i, c in enumerate(counts)
    ]
    return bag_info(
        file_name="s_0.mcap",
        start_ns=1797950717000000000,
        duration_ns=sum(counts) * 1000,
        message_count=sum(counts),
        topics=topics,
        custom=custom,
    )


def test_rewrites_are_the_whole_dump_byte_for_byte() -> None:
    text = MetadataText()
    for counts, custom in (
        ([0, 0, 0], {}),
        ([1, 20, 300], ODD),  # every entry now comes from the cache
        ([4_000_000_000, 5, 0], {**ODD, "nbvs.state": "complete"}),
        ([7, 7], ODD),  # a topic fewer
        ([1, 2, 3, 4], {}),  # a new topic: dumped once more
    ):
        info = _info(counts, custom)
        got = text.render(info)
        assert got == dump_yaml({ROOT_KEY: info})
        doc = yaml.safe_load(got)[ROOT_KEY]
        assert [t["message_count"] for t in doc["topics_with_message_count"]] == counts
        assert doc["custom_data"] == custom


def test_a_shared_value_is_written_out_not_aliased() -> None:
    info = _info([3, 4], ODD, shared_qos=True)
    got = MetadataText().render(info)
    assert got == dump_yaml({ROOT_KEY: info})
    assert "&id" not in got and "*id" not in got  # yaml-cpp never writes anchors


def test_a_mapping_of_another_shape_is_dumped_whole() -> None:
    for info in (
        _info([], {}),  # no topics
        {**_info([1], {}), "topics_with_message_count": [{"message_count": 1}]},
        {
            **_info([1], {}),
            "topics_with_message_count": [
                {**topic_entry("/x", "std_msgs/msg/String", _qos(1), "h", 0), "message_count": True}
            ],
        },
        {"version": 9, "topics_with_message_count": _info([2], {})["topics_with_message_count"]},
    ):
        assert MetadataText().render(info) == dump_yaml({ROOT_KEY: info})
