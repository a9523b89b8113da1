"""Safety limits: voltage range, slew rate (with the periodic wrap-around) and force range."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nbvs_ros.core.control.limits import LimitViolation, check_force_limits, check_limits


def test_check_limits() -> None:
    u = np.array([0.0, 1.0, 2.0, 9.0, 1.0])
    check_limits(u, -10, 10, 10 * 8.0, 10.0)
    with pytest.raises(LimitViolation, match=r"u_V\[3\] = 9 V exceeds v_max_V = 5 V") as info:
        check_limits(u, -10, 5, math.inf, 10.0)
    assert (info.value.limit, info.value.index, info.value.value) == ("v_max_V", 3, 9.0)
    assert isinstance(info.value, ValueError)
    with pytest.raises(LimitViolation, match=r"below v_min_V") as info:
        check_limits(u, 0.5, 10, math.inf, 10.0)
    assert info.value.index == 0
    with pytest.raises(LimitViolation, match=r"slew \|u_V\[3\] - u_V\[2\]\| \* rate = 70 V/s"):
        check_limits(u, -10, 10, 50.0, 10.0)
    with pytest.raises(LimitViolation) as info:  # wrap-around step 5 -> 0 reported at index 0
        check_limits([0.0, 0.5, 1.0, 5.0], -10, 10, 40.0, 10.0)
    assert info.value.index == 0 and info.value.value == pytest.approx(50.0)
    check_limits([0.0, 0.5, 1.0, 1.5], -10, 10, 5.0, 10.0, periodic=False)
    with pytest.raises(LimitViolation, match=r"slew \|u_V\[0\] - u_V\[3\]\|"):
        check_limits([0.0, 0.5, 1.0, 1.5], -10, 10, 5.0, 10.0, periodic=True)
    with pytest.raises(LimitViolation, match="not finite"):
        check_limits([0.0, np.nan], -10, 10, math.inf, 10.0)


def test_check_force_limits() -> None:
    check_force_limits([1e-9, 2e-9], 0.0, 5e-9)
    with pytest.raises(LimitViolation, match=r"force\[1\] = 0 N is not above force_min_N") as i:
        check_force_limits([1e-9, 0.0], 0.0)
    assert i.value.limit == "force_min_N" and i.value.index == 1
    with pytest.raises(LimitViolation, match="exceeds force_max_N"):
        check_force_limits([1e-9, 6e-9], 0.0, 5e-9)
