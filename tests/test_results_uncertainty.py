"""Session summary and PronySeries budget fields: used only when the message has them."""

from __future__ import annotations

import math
from types import SimpleNamespace

from nbvs_msgs.msg import PronySeries

from nbvs_ros.msgconv import PRONY_UNCERTAINTY_FIELDS, set_prony_uncertainty
from nbvs_ros.session.results import uncertainty_keys


def test_before_the_message_change_nothing_is_added():
    msg = PronySeries()
    have = set(msg.get_fields_and_field_types())
    names = {n for n, _ in PRONY_UNCERTAINTY_FIELDS}
    if names & have:  # the lead added the fields: covered by the next test
        return
    assert set_prony_uncertainty(msg, SimpleNamespace(budget=None)) == []
    assert uncertainty_keys(msg) == {}


class _FakeMsg(SimpleNamespace):
    """A PronySeries after the proposed change (the budget fields exist)."""

    def get_fields_and_field_types(self):
        return {n: "double" for n, _ in PRONY_UNCERTAINTY_FIELDS} | {
            "unknown_calibration_sources": "sequence<string>"
        }


def test_after_the_message_change_fields_round_trip():
    budget = SimpleNamespace(
        instantaneous_modulus_calibration_stderr_Pa=30.0,
        relaxed_modulus_calibration_stderr_Pa=10.0,
        instantaneous_modulus_total_stderr_Pa=math.hypot(30.0, 4.0),
        relaxed_modulus_total_stderr_Pa=math.hypot(10.0, 1.0),
        relative_calibration_stderr=0.05,
        unknown=("poisson_ratio",),
    )
    result = SimpleNamespace(
        budget=budget,
        instantaneous_modulus_stderr_Pa=4.0,
        relaxed_modulus_stderr_Pa=1.0,
        J0_dc_per_Pa=None,  # self-consistent static: no independent DC value
        J0_dc_stderr_per_Pa=None,
    )
    msg = _FakeMsg()
    assert len(set_prony_uncertainty(msg, result)) == len(PRONY_UNCERTAINTY_FIELDS) + 1
    keys = uncertainty_keys(msg)
    assert keys["relaxed_modulus_total_stderr_Pa"] == math.hypot(10.0, 1.0)
    assert keys["instantaneous_modulus_stderr_Pa"] == 4.0
    assert keys["J0_dc_per_Pa"] is None  # NaN in the message -> None in the JSON
    assert keys["unknown_calibration_sources"] == ["poisson_ratio"]
