"""Fixtures of the node tests: nodes built in the test's process (see graph_helpers)."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from tests.nodes.graph_helpers import InProcGraph


@pytest.fixture
def inproc(ros_context) -> Iterator[InProcGraph]:
    """An :class:`InProcGraph` on the test's own domain and context, torn down afterwards:
    ``inproc.start("recorder", overrides={"recorder": {"bag_root": str(tmp_path)}})``."""
    graph = InProcGraph(ros_context)
    try:
        yield graph
    finally:
        graph.close()
