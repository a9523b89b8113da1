"""Run assembly: gaps, overlaps and late blocks fail the run instead of being bridged."""

from __future__ import annotations

import numpy as np
import pytest

from nbvs_ros.msgconv import make_block
from nbvs_ros.stream import RunAssembler, StreamError, block_data, split_blocks


def blocks(n: int, size: int, run: str = "r"):
    x = np.arange(n, dtype=float)
    parts = split_blocks(n, size)
    return x, [
        make_block(
            run,
            "force",
            "N",
            x[a:b],
            first_sample_index=a,
            sample_rate_hz=50e3,
            block_index=i,
            last=i == len(parts) - 1,
            record_start_index=10,
            record_length=n - 20,
        )
        for i, (a, b) in enumerate(parts)
    ]


def test_in_order_blocks_reassemble_exactly():
    x, msgs = blocks(12345, 1000)
    asm = RunAssembler("r")
    for m in msgs:
        asm.add(m)
    assert asm.complete
    np.testing.assert_array_equal(asm.samples, x)
    np.testing.assert_array_equal(asm.record(), x[10:-10])
    np.testing.assert_array_equal(block_data(msgs[3]), x[3000:4000])


def test_missing_block_is_a_gap():
    _, msgs = blocks(5000, 1000)
    asm = RunAssembler("r")
    asm.add(msgs[0])
    with pytest.raises(StreamError, match="1000 samples lost"):
        asm.add(msgs[2])
    with pytest.raises(StreamError):
        asm.record()


def test_repeated_block_and_replay_after_last():
    _, msgs = blocks(3000, 1000)
    asm = RunAssembler("r")
    asm.add(msgs[0])
    with pytest.raises(StreamError, match="overlap or repeat"):
        asm.add(msgs[0])
    asm2 = RunAssembler("r")
    for m in msgs:
        asm2.add(m)
    asm2.add(msgs[1])  # a replay after completion changes nothing and breaks nothing
    np.testing.assert_array_equal(asm2.samples, np.arange(3000.0))


def test_incomplete_run_has_no_record():
    _, msgs = blocks(3000, 1000)
    asm = RunAssembler("r")
    asm.add(msgs[0])
    with pytest.raises(StreamError, match="incomplete"):
        asm.record()
