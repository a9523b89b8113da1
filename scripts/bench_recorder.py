#!/usr/bin/env python
"""Recorder throughput: a publisher streams SignalBlocks while the recorder node writes the bag.

The recorder runs as its own process (as in the graph) on a private DDS domain; this process
publishes /nbvs/force blocks of float64 samples paced at each target rate for ``--seconds``,
inside a session (start/end events), then counts what reached the bag.  Prints offered and
recorded MB/s and samples/s and the number of lost blocks per rate.  Figures, not a test.

    .venv/bin/python scripts/bench_recorder.py [--rates 2 4 8 16] [--block 10000]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import rclpy
from nbvs_msgs.msg import SignalBlock
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from std_msgs.msg import String

from nbvs_ros.bag import BagReader
from nbvs_ros.graph import BLOCK_QOS, EVENT_QOS, LATCHED_QOS, Topics
from nbvs_ros.launch import node_argv
from nbvs_ros.msgconv import make_block
from nbvs_ros.procs import ProcessGroup, allocate_domain_id, ros_env


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--rates", type=float, nargs="+", default=[2.0, 4.0, 8.0, 16.0], help="target rates in MS/s"
    )
    ap.add_argument("--block", type=int, default=10_000, help="samples per block")
    ap.add_argument("--seconds", type=float, default=4.0)
    ap.add_argument("--verbose", action="store_true", help="print the recorder's log")
    args = ap.parse_args()
    work = Path(tempfile.mkdtemp(prefix="bench-recorder-"))
    with allocate_domain_id() as lease:
        group = ProcessGroup(env=ros_env(lease.domain_id))
        cfg = work / "recorder.yaml"
        cfg.write_text(f"recorder:\n  ros__parameters:\n    bag_root: {work / 'bags'}\n")
        group.start(
            "recorder", [node_argv("recorder", work)[0], "--ros-args", "--params-file", str(cfg)]
        )
        ctx = Context()
        rclpy.init(context=ctx, domain_id=lease.domain_id)
        node = Node("bench_publisher", context=ctx)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        threading.Thread(target=ex.spin, daemon=True).start()
        pub = node.create_publisher(SignalBlock, Topics.FORCE, BLOCK_QOS.profile())
        ev = node.create_publisher(String, Topics.SESSION, EVENT_QOS.profile())
        status: dict = {}
        node.create_subscription(
            String,
            "/nbvs/recorder/status",
            lambda m: status.update(json.loads(m.data)),
            LATCHED_QOS.profile(),
        )
        deadline = time.monotonic() + 30
        while (
            pub.get_subscription_count() < 1 or ev.get_subscription_count() < 1
        ) and time.monotonic() < deadline:
            time.sleep(0.05)
        x = np.random.default_rng(0).standard_normal(args.block)
        print(
            f"block = {args.block} float64 samples ({args.block * 8 / 1e3:.0f} kB), "
            f"{args.seconds:g} s per rate"
        )
        print(f"{'target MS/s':>12}{'offered MS/s':>14}{'recorded MB/s':>15}{'lost blocks':>13}")
        try:
            for rate in args.rates:
                sid = f"bench-{rate:g}"
                status.clear()
                ev.publish(String(data=json.dumps({"event": "start", "session_id": sid})))
                t_wait = time.monotonic() + 10
                while status.get("session_id") != sid and time.monotonic() < t_wait:
                    time.sleep(0.01)
                n_blocks = int(rate * 1e6 * args.seconds / args.block)
                period = args.block / (rate * 1e6)
                t0 = time.monotonic()
                for i in range(n_blocks):
                    due = t0 + i * period
                    now = time.monotonic()
                    if due > now:
                        time.sleep(due - now)
                    pub.publish(
                        make_block(
                            sid,
                            "force",
                            "N",
                            x,
                            first_sample_index=i * args.block,
                            sample_rate_hz=rate * 1e6,
                            block_index=i,
                            last=i == n_blocks - 1,
                        )
                    )
                t_pub = time.monotonic() - t0
                ev.publish(String(data=json.dumps({"event": "end", "session_id": sid})))
                t_wait = time.monotonic() + 60
                while status.get("state") != "closed" and time.monotonic() < t_wait:
                    time.sleep(0.02)
                got = BagReader(work / "bags" / sid).counts.get(Topics.FORCE, 0)
                offered = n_blocks * args.block / t_pub / 1e6
                mb = got * args.block * 8 / t_pub / 1e6
                print(f"{rate:>12g}{offered:>14.2f}{mb:>15.1f}{n_blocks - got:>13d}", flush=True)
        finally:
            ex.shutdown(timeout_sec=1.0)
            node.destroy_node()
            rclpy.shutdown(context=ctx)
            group.stop()
            if args.verbose:
                print("\n".join(group.children[0].lines[-20:]), file=sys.stderr)
    print(f"bags in {work / 'bags'}", file=sys.stderr)


if __name__ == "__main__":
    main()
