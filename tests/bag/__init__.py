"""Helpers of the bag tests: real nbvs_msgs messages, bags written with BagWriter, a child writer.

Everything is real: rclpy serialization, MCAP files on disk, separate processes.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
INTEROP = Path(__file__).with_name("interop_reader.py")
SIGNAL_BLOCK = "nbvs_msgs/msg/SignalBlock"
T0 = 1_797_000_000_000_000_000


def sample_messages() -> list[tuple[str, str, int, object]]:
    """(topic, type, log_time_ns, message) of a small session: 2 runs x 2 signals, 4 blocks."""
    from nbvs_msgs.msg import IterationReport, PronySeries, Waveform
    from std_msgs.msg import String

    from nbvs_ros.graph import Topics
    from nbvs_ros.msgconv import make_block

    rng = np.random.default_rng(5)
    out: list[tuple[str, str, int, object]] = []
    t = T0
    wf = Waveform(
        waveform_id="w1",
        kind="band_limited_white_noise",
        unit="N",
        sample_rate_hz=50_000.0,
        cutoff_hz=4500.0,
        parameters_json='{"seed": 3}',
    )
    wf.samples = rng.standard_normal(3000).tolist()
    out.append((Topics.TRAJECTORY, "nbvs_msgs/msg/Waveform", t, wf))
    out.append(
        (
            Topics.SESSION,
            "std_msgs/msg/String",
            t + 1,
            String(data=json.dumps({"event": "start", "session_id": "s-test"})),
        )
    )
    for r, surface in enumerate(("soft", "hard")):
        run_id = f"s-test-it01-{surface}"
        for topic, signal, unit in ((Topics.COMMAND, "command", "V"), (Topics.FORCE, "force", "N")):
            for i in range(4):
                n = 1000 + 250 * i
                first = sum(1000 + 250 * k for k in range(i))
                t += 1000
                out.append(
                    (
                        topic,
                        SIGNAL_BLOCK,
                        t,
                        make_block(
                            run_id,
                            signal,
                            unit,
                            rng.standard_normal(n),
                            first_sample_index=first,
                            sample_rate_hz=50_000.0,
                            block_index=i,
                            last=i == 3,
                            record_start_index=500,
                            record_length=4000,
                            surface=surface,
                        ),
                    )
                )
        out.append(
            (
                Topics.ITERATION,
                "nbvs_msgs/msg/IterationReport",
                t + 1,
                IterationReport(
                    iteration=r,
                    run_id=run_id,
                    e2_percent=12.5 / (r + 1),
                    einf_percent=30.0,
                    converged=r == 1,
                ),
            )
        )
    pr = PronySeries(session_id="s-test", method="joint", order=2, j0_per_pa=1e-6)
    pr.j_per_pa = [1e-7, 2e-7]
    pr.tau_s = [5e-5, 1e-3]
    out.append((Topics.PRONY, "nbvs_msgs/msg/PronySeries", t + 10, pr))
    return out


def write_sample_bag(bag_dir: Path, **writer_kw) -> list[tuple[str, str, int, bytes]]:
    """Write ``sample_messages`` with BagWriter; returns what was written (serialized)."""
    from nbvs_ros.bag import BagWriter, serialize
    from nbvs_ros.graph import BLOCK_QOS, EVENT_QOS, LATCHED_QOS

    qos = {
        SIGNAL_BLOCK: BLOCK_QOS.profile(),
        "std_msgs/msg/String": EVENT_QOS.profile(),
        "nbvs_msgs/msg/IterationReport": EVENT_QOS.profile(),
    }
    written = []
    with BagWriter(bag_dir, **writer_kw) as w:
        w.set_custom_data("session_id", "s-test")
        for topic, typ, t, msg in sample_messages():
            w.add_topic(topic, typ, [qos.get(typ, LATCHED_QOS.profile())])
            data = serialize(msg)
            w.write(topic, data, t)
            written.append((topic, typ, t, data))
    return written


def run_interop(bag_dir: Path) -> dict:
    """Counts etc. from tests/bag/interop_reader.py in a separate, isolated (-I) interpreter."""
    proc = subprocess.run(
        [sys.executable, "-I", str(INTEROP), str(bag_dir)],
        capture_output=True,
        text=True,
        timeout=120,
        cwd="/",
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


CHILD = """
import sys, time
import numpy as np
sys.path.insert(0, {repo!r})
from rclpy.serialization import serialize_message
from std_msgs.msg import String
from nbvs_ros.bag import BagWriter
from nbvs_ros.graph import BLOCK_QOS, Topics
from nbvs_ros.msgconv import make_block
w = BagWriter({bag!r}, chunk_size_bytes={chunk})
w.add_topic(Topics.FORCE, "nbvs_msgs/msg/SignalBlock", [BLOCK_QOS.profile()])
w.add_topic(Topics.SESSION, "std_msgs/msg/String")
w.set_custom_data("session_id", "s-kill")
w.write(Topics.SESSION, serialize_message(String(data="start")), time.time_ns())
x = np.arange({n}, dtype=float)
i = 0
while True:
    b = make_block("s-kill-run", "force", "N", x + i * {n}, first_sample_index=i * {n},
                   sample_rate_hz=50000.0, block_index=i, last=False)
    w.write(Topics.FORCE, serialize_message(b), time.time_ns())
    i += 1
    if i % 20 == 0:
        time.sleep(0.002)
"""


def start_child_writer(bag_dir: Path, chunk: int, n: int) -> subprocess.Popen:
    """A separate process writing SignalBlocks into ``bag_dir`` until it is killed."""
    code = CHILD.format(repo=str(REPO), bag=str(bag_dir), chunk=chunk, n=n)
    return subprocess.Popen(
        [sys.executable, "-c", code], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )


def wait_for_size(path: Path, size: int, proc: subprocess.Popen, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise AssertionError(f"child writer died: {proc.stderr.read().decode()}")
        if path.exists() and path.stat().st_size >= size:
            return
        time.sleep(0.05)
    raise AssertionError(f"{path} did not reach {size} bytes")
