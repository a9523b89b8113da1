"""Ids that are paths: the real recorder over DDS writes nothing outside its bag_root (the
recorder built in the test's process, its events published by the test's node)."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

import pytest

pytestmark = [pytest.mark.ros, pytest.mark.fault]


def tree(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


def test_session_events_with_unsafe_ids_create_nothing_outside_bag_root(
    inproc, tmp_path, monkeypatch
):
    from std_msgs.msg import String

    from nbvs_ros.graph import EVENT_QOS, LATCHED_QOS, Topics

    work = tmp_path / "work"
    bag_root = work / "bags"
    work.mkdir()
    outside_abs = tmp_path / "abs-target"
    hostile = [
        str(outside_abs),  # an absolute path
        "../../escaped",  # bag_root/../../escaped = tmp_path/escaped
        "..",
        "a/../../b",
    ]
    monkeypatch.chdir(work)  # the node's working directory, as the launcher's cwd: a write
    # relative to it would land under tmp_path too, where the check below sees it
    inproc.start("recorder", overrides={"recorder": {"bag_root": str(bag_root)}})
    node = inproc.client
    statuses: list[dict] = []
    got = threading.Condition()

    def on_status(msg: String) -> None:
        with got:
            statuses.append(json.loads(msg.data))
            got.notify_all()

    node.create_subscription(String, Topics.RECORDER_STATUS, on_status, LATCHED_QOS.profile())
    pub = node.create_publisher(String, Topics.SESSION, EVENT_QOS.profile())

    def wait_status(pred, timeout_s: float = 30.0) -> dict:
        deadline = time.monotonic() + timeout_s
        with got:
            while True:
                hit = next((s for s in statuses if pred(s)), None)
                if hit is not None:
                    return hit
                left = deadline - time.monotonic()
                inproc.check_alive()  # NodeDied: a recorder callback raised
                assert left > 0, f"no such status; got {statuses}"
                got.wait(min(left, 0.2))

    wait_status(lambda s: s["state"] == "idle", 60.0)
    while pub.get_subscription_count() == 0:
        time.sleep(0.05)
    time.sleep(0.3)
    pub.publish(String(data="[1, 2]"))  # valid JSON, not an object
    for sid in hostile:
        pub.publish(String(data=json.dumps({"event": "start", "session_id": sid})))
        err = wait_status(lambda s, sid=sid: s["state"] == "error" and s["session_id"] == sid)
        assert "session id" in err["error"] and "\n" not in err["error"], err
    pub.publish(String(data=json.dumps({"event": "start", "session_id": "good-1"})))
    wait_status(lambda s: s["state"] == "recording" and s["session_id"] == "good-1")
    pub.publish(String(data=json.dumps({"event": "end", "session_id": "good-1"})))
    wait_status(lambda s: s["state"] == "closed" and s["session_id"] == "good-1")

    # The filesystem is the truth: one bag, under bag_root, and nothing anywhere else.
    assert not outside_abs.exists()
    assert not (tmp_path / "escaped").exists() and not (tmp_path / "b").exists()
    assert tree(tmp_path) - {"work", "work/bags"} == {
        p for p in tree(tmp_path) if p.startswith("work/bags/good-1")
    }
    assert (bag_root / "good-1" / "metadata.yaml").is_file()
    inproc.check_alive()
    log = inproc.log("recorder")
    assert "Traceback" not in log, log[-2000:]
