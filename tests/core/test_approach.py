"""Static hold fit: the least-squares gain and contact offset of a multi-level hold."""

from __future__ import annotations

import pytest

from nbvs_ros.core.approach import hold_fit, static_gain_from_hold


def test_static_gain_from_hold() -> None:
    assert static_gain_from_hold([1.0, 3.0], [2.0, 6.0]) == pytest.approx(2.0)


def test_hold_fit_validation() -> None:
    with pytest.raises(ValueError, match="at least 2 different drive levels"):
        hold_fit([1.0, 1.0], [2.0, 3.0])
    with pytest.raises(ValueError, match="did not respond"):
        hold_fit([1.0, 2.0], [3.0, 3.0])
