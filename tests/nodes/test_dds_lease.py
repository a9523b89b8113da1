"""The project's Fast DDS profile: a participant killed without a goodbye leaves its peers'
graph view after the 5 s lease, not Fast DDS's default 20 s.

Truths: the XML file Fast DDS reads (parsed here with ElementTree) and the graph as another
participant sees it over real DDS.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET

import pytest
from rclpy.node import Node

from nbvs_ros.procs import (
    DDS_LEASE_S,
    DDS_PROFILE,
    DDS_PROFILE_VARS,
    FASTDDS_DEFAULT_LEASE_S,
    dds_lease_s,
    default_dds_profile,
    default_discovery,
    ros_env,
)

NS = {"d": "http://www.eprosima.com"}

_VICTIM = """
import rclpy
rclpy.init()
node = rclpy.create_node("lease_victim")
print("up", flush=True)
while True:
    rclpy.spin_once(node, timeout_sec=0.5)
"""


def test_the_profile_file_says_the_lease_the_code_assumes() -> None:
    root = ET.parse(DDS_PROFILE).getroot()
    part = root.find("d:profiles/d:participant", NS)
    assert part is not None and part.get("is_default_profile") == "true"
    disc = part.find("d:rtps/d:builtin/d:discovery_config", NS)
    assert disc is not None
    lease = disc.find("d:leaseDuration", NS)
    announce = disc.find("d:leaseAnnouncement", NS)
    assert lease is not None and announce is not None

    def seconds(el: ET.Element) -> float:
        return float(el.findtext("d:sec", namespaces=NS)) + 1e-9 * float(
            el.findtext("d:nanosec", namespaces=NS)
        )

    assert seconds(lease) == DDS_LEASE_S
    # several announcements per lease: one late announcement under load is not a death
    assert seconds(lease) / seconds(announce) >= 4


def test_a_profile_of_the_users_own_is_kept() -> None:
    env = {DDS_PROFILE_VARS[1]: "/etc/lab/fastdds.xml"}
    default_dds_profile(env)
    assert env == {DDS_PROFILE_VARS[1]: "/etc/lab/fastdds.xml"}
    assert dds_lease_s(env) == FASTDDS_DEFAULT_LEASE_S
    env = {}
    assert default_discovery(env) == "LOCALHOST"
    assert env[DDS_PROFILE_VARS[0]] == str(DDS_PROFILE)
    assert dds_lease_s(env) == DDS_LEASE_S


@pytest.mark.ros
def test_a_killed_participant_leaves_the_graph_within_the_lease(ros_context, domain_id) -> None:
    watcher = Node("lease_watcher", context=ros_context)
    victim = subprocess.Popen(
        [sys.executable, "-c", _VICTIM],
        env=ros_env(domain_id),
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert victim.stdout is not None and victim.stdout.readline().strip() == "up"
        deadline = time.monotonic() + 30
        while "lease_victim" not in watcher.get_node_names():
            assert time.monotonic() < deadline, "the victim never appeared in the graph"
            time.sleep(0.05)
        victim.send_signal(signal.SIGKILL)
        victim.wait(timeout=10)
        killed = time.monotonic()
        while "lease_victim" in watcher.get_node_names():
            assert time.monotonic() - killed < FASTDDS_DEFAULT_LEASE_S - 5, (
                "still listed: the 5 s lease of the project's profile is not in force"
            )
            time.sleep(0.05)
        gone_s = time.monotonic() - killed
        # not a clean exit (that leaves at once): the lease did it
        assert gone_s > 0.5 * DDS_LEASE_S, gone_s
    finally:
        if victim.poll() is None:
            victim.kill()
        victim.wait()
        watcher.destroy_node()
