"""The session's "has this node left the graph" check used while it waits for a withdraw
after a failure (``nbvs_ros.session.client._gone_watch``).

The graph's answer (``get_node_names``) is the input here, scripted poll by poll with the
poll times; a real graph that stops under the session is
tests/commands/test_calibrate_cli.py::test_a_graph_stopped_after_a_death_parks_the_stage.
"""

from __future__ import annotations

import pytest

from nbvs_ros.session import client as session_client
from nbvs_ros.session.options import SessionError


class _Graph:
    """The node names a graph lists at each poll."""

    def __init__(self, *polls: list[str]) -> None:
        self.polls = list(polls)

    def get_node_names(self) -> list[str]:
        return self.polls.pop(0)


def _run(polls: list[tuple[float, list[str]]], gone_after_s: float = 2.0) -> int:
    """Polls (time s, names) until the check raises; the index of the raising poll, or -1."""
    now = [0.0]

    def clock() -> float:
        return now[0]

    check = session_client._gone_watch(
        _Graph(*[n for _, n in polls]), "probe_controller", gone_after_s, clock
    )
    for i, (t, _names) in enumerate(polls):
        now[0] = t
        try:
            check()
        except SessionError as exc:
            assert "probe_controller left the graph" in str(exc)
            return i
    return -1


def test_present_node_never_counts_as_gone() -> None:
    assert _run([(t, ["probe_controller", "xy_stage"]) for t in range(10)]) == -1


def test_one_missing_poll_is_not_gone() -> None:
    names = ["probe_controller"]
    polls = [(0.0, names), (0.25, []), (0.5, names), (3.0, names), (10.0, names)]
    assert _run(polls) == -1


def test_missing_for_gone_after_s_is_gone() -> None:
    polls = [(0.0, []), (1.0, []), (1.99, []), (2.0, []), (2.25, [])]
    assert _run(polls) == 3  # first seen missing at 0.0, gone at 2.0


@pytest.mark.parametrize("back_at", [1.0, 1.9])
def test_coming_back_restarts_the_clock(back_at: float) -> None:
    polls = [(0.0, []), (back_at, ["probe_controller"]), (2.5, []), (4.0, []), (4.5, [])]
    assert _run(polls) == 4  # missing again from 2.5: gone at 4.5
