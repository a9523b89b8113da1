"""Table I tracking errors: E2 / Einf on the whole signals and on the AC part."""

from __future__ import annotations

import numpy as np
import pytest

from nbvs_ros.core.control.tracking import tracking_errors


def test_tracking_error_definitions() -> None:
    zd = np.array([3.0, 4.0, 2.0, 3.0])
    z = np.array([3.0, 4.5, 2.0, 3.0])
    e = tracking_errors(z, zd)
    assert e.e2_percent == pytest.approx(100 * 0.5 / np.linalg.norm(zd))
    assert e.einf_percent == pytest.approx(100 * 0.5 / 4.0)
    assert e.e2_ac_percent == pytest.approx(100 * 0.5 / np.linalg.norm(zd - 3.0))
    assert e.einf_ac_percent == pytest.approx(100 * 0.5 / 1.0)
