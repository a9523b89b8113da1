"""The one waiting primitive: value, timeout message, abort, condition wake-up, futures."""

from __future__ import annotations

import concurrent.futures
import threading

import pytest

from nbvs_ros.waiting import WaitTimeout, wait_future, wait_until


class Failed(RuntimeError):
    pass


def test_returns_the_first_truthy_value():
    calls = iter([None, 0, "", "done"])
    assert wait_until(lambda: next(calls), 5.0, "never", poll_s=0.001) == "done"


def test_timeout_raises_the_given_error_with_a_lazy_message():
    seen = []

    def message() -> str:
        seen.append(1)
        return "the plant stopped answering (3/8 blocks)"

    with pytest.raises(Failed, match=r"3/8 blocks"):
        wait_until(lambda: False, 0.05, message, error=Failed, poll_s=0.01)
    assert seen == [1]  # built once, only on timeout


def test_default_error_is_a_timeout_error():
    with pytest.raises(TimeoutError, match="nothing came"):
        wait_until(lambda: False, 0.01, "nothing came", poll_s=0.005)
    assert issubclass(WaitTimeout, TimeoutError)


def test_check_aborts_the_wait():
    def check() -> None:
        raise Failed("node z_piezo_driver died")

    with pytest.raises(Failed, match="died"):
        wait_until(lambda: False, 60.0, "unused", check=check)


def test_condition_notify_wakes_the_waiter():
    cond = threading.Condition()
    box: dict = {}

    def producer() -> None:
        with cond:
            box["v"] = 42
            cond.notify_all()

    threading.Timer(0.05, producer).start()
    # poll_s far beyond the test's patience: only a notify can end this wait in time.
    assert wait_until(lambda: box.get("v"), 30.0, "no value", cond=cond, poll_s=30.0) == 42


def test_future_result_and_timeout():
    fut: concurrent.futures.Future = concurrent.futures.Future()
    threading.Timer(0.02, fut.set_result, args=("answer",)).start()
    assert wait_future(fut, 10.0, "get_state") == "answer"
    with pytest.raises(Failed, match=r"get_state: no answer within 0.05 s"):
        wait_future(concurrent.futures.Future(), 0.05, "get_state", error=Failed)
