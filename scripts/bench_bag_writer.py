#!/usr/bin/env python
"""Benchmark of BagWriter: sustained serialize + write throughput of SignalBlock payloads.

For 5 000- and 50 000-sample float64 blocks, builds each block (``make_block``), serializes it
(``rclpy.serialization.serialize_message``) and writes it with ``BagWriter`` into a temporary
bag until ``--mb`` MB are written, including ``close()``; prints MB/s and samples/s, the median
of ``--repeat`` runs.  Usage: ``.venv/bin/python scripts/bench_bag_writer.py [--mb 200]``.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
from rclpy.serialization import serialize_message

from nbvs_ros.bag.writer import DEFAULT_CHUNK_SIZE, BagWriter
from nbvs_ros.graph import BLOCK_QOS, Topics
from nbvs_ros.msgconv import make_block


def one_run(n_samples: int, total_mb: float, chunk: int, compression: str | None) -> float:
    """Seconds to serialize and write ``total_mb`` MB of ``n_samples``-sample blocks."""
    rng = np.random.default_rng(1)
    pool = rng.standard_normal(1 << 22)  # distinct noise per block: no free compression
    starts = rng.integers(0, pool.size - n_samples, size=256)
    n_blocks = max(1, int(total_mb * 1e6 / (8 * n_samples)))
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        w = BagWriter(Path(tmp) / "bench", chunk_size_bytes=chunk, compression=compression)
        w.add_topic(Topics.FORCE, "nbvs_msgs/msg/SignalBlock", [BLOCK_QOS.profile()])
        for i in range(n_blocks):
            x = pool[starts[i % starts.size] :][:n_samples]
            msg = make_block(
                "bench-run",
                "force",
                "N",
                x,
                first_sample_index=i * n_samples,
                sample_rate_hz=50_000.0,
                block_index=i,
                last=i == n_blocks - 1,
            )
            w.write(Topics.FORCE, serialize_message(msg), time.time_ns())
        w.close()
        return (time.perf_counter() - t0) / n_blocks


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--mb", type=float, default=200.0, help="payload MB per run (default 200)")
    ap.add_argument("--repeat", type=int, default=3, help="runs per size (default 3)")
    ap.add_argument(
        "--chunk-mb",
        type=float,
        default=DEFAULT_CHUNK_SIZE / 2**20,
        help="chunk size in MiB (default: the writer's default)",
    )
    ap.add_argument("--compression", choices=("none", "zstd", "lz4"), default="none")
    args = ap.parse_args()
    comp = None if args.compression == "none" else args.compression
    chunk = int(args.chunk_mb * 2**20)
    print(
        f"BagWriter, chunk {args.chunk_mb:g} MiB, compression {args.compression}, "
        f"{args.mb:g} MB per run, median of {args.repeat}"
    )
    for n in (5_000, 50_000):
        per_block = statistics.median(one_run(n, args.mb, chunk, comp) for _ in range(args.repeat))
        sps = n / per_block
        print(
            f"  {n:>6}-sample blocks: {per_block * 1e3:7.3f} ms/block  "
            f"{8 * sps / 1e6:7.1f} MB/s  {sps / 1e6:6.2f} MS/s (target 2 MS/s)"
        )


if __name__ == "__main__":
    main()
