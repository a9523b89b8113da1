"""Prandtl-Ishlinskii hysteresis: play-operator identities against closed-form theory."""

from __future__ import annotations

import numpy as np
import pytest

from nbvs_ros.core.physics.hysteresis import HysteresisParams, PrandtlIshlinskii


def segments(points: list[float], n_per: int) -> np.ndarray:
    """Piecewise-linear path through ``points``, ``n_per`` samples per segment."""
    out = [np.array([points[0]])]
    for a, b in zip(points[:-1], points[1:], strict=True):
        out.append(np.linspace(a, b, n_per + 1)[1:])
    return np.concatenate(out)


def test_single_play_operator_matches_closed_form_branches() -> None:
    r, A = 1.5, 4.0
    op = PrandtlIshlinskii(HysteresisParams(thresholds_V=(r,), weights=(1.0,)))
    u = segments([0.0, A, -A, A, -A], 400)
    y = op.process(u)
    # virgin branch 0 -> A: y = max(0, u - r)
    n = 401
    np.testing.assert_allclose(y[:n], np.maximum(0.0, u[:n] - r), atol=1e-12)
    # descending A -> -A: y = min(A - r, u + r); ascending -A -> A: y = max(-A + r, u - r)
    desc = slice(n, 2 * n - 1)
    np.testing.assert_allclose(y[desc], np.minimum(A - r, u[desc] + r), atol=1e-12)
    asc = slice(2 * n - 1, 3 * n - 2)
    np.testing.assert_allclose(y[asc], np.maximum(-A + r, u[asc] - r), atol=1e-12)


def test_identity_when_no_hysteresis() -> None:
    u = np.random.default_rng(0).normal(0, 5, 1000)
    np.testing.assert_array_equal(PrandtlIshlinskii(HysteresisParams.none()).process(u), u)


def test_loop_width_matches_theory_for_known_weights() -> None:
    thr = (0.0, 1.0, 2.0, 6.0)
    w = (0.5, 0.2, 0.2, 0.1)
    A, c = 5.0, 20.0
    op = PrandtlIshlinskii(HysteresisParams(thresholds_V=thr, weights=w))
    op.process(segments([0.0, c + A, c - A], 1000))  # settle onto the periodic loop
    up = op.process(segments([c - A, c + A], 2000))
    down = op.process(segments([c + A, c - A], 2000))
    i_mid = 1000  # u = c on both branches
    width = down[i_mid] - up[i_mid]
    span = up[-1] - down[-1]
    # theory: operator j contributes 2 w_j min(r_j, A - r_j)+ to the width, 2 w_j (A - r_j)+
    width_theory = sum(2 * wj * max(min(rj, A - rj), 0.0) for rj, wj in zip(thr, w, strict=True))
    span_theory = sum(2 * wj * max(A - rj, 0.0) for rj, wj in zip(thr, w, strict=True))
    assert width == pytest.approx(width_theory, rel=1e-12)
    assert span == pytest.approx(span_theory, rel=1e-12)
    assert HysteresisParams(thr, w).loop_width_fraction(A) == pytest.approx(
        width_theory / span_theory, rel=1e-12
    )


def test_default_loop_width_is_5_to_7_percent_at_20V_peak_to_peak() -> None:
    params = HysteresisParams()
    op = PrandtlIshlinskii(params)
    op.process(segments([0.0, 30.0, 10.0], 500))
    up = op.process(segments([10.0, 30.0], 2000))
    down = op.process(segments([30.0, 10.0], 2000))
    frac = (down[1000] - up[1000]) / (up[-1] - down[-1])
    assert 0.05 <= frac <= 0.07
    assert params.asymptotic_gain == pytest.approx(1.0)


def test_rate_independence() -> None:
    pts = [0.0, 12.0, -3.0, 7.0, 1.0, 15.0, 5.0]
    slow = PrandtlIshlinskii().process(segments(pts, 1000))
    fast = PrandtlIshlinskii().process(segments(pts, 10))
    # same values at the turning points (and at every shared fraction of a segment)
    np.testing.assert_allclose(slow[::100], fast, rtol=0, atol=1e-12)


def test_wiping_out_property() -> None:
    # a minor loop inside the major one is erased once the input exceeds its maximum
    direct = PrandtlIshlinskii().process(segments([0.0, 20.0, 5.0, 16.0], 300))
    op = PrandtlIshlinskii()
    minor = op.process(segments([0.0, 20.0, 5.0, 12.0, 8.0, 16.0], 300))
    assert minor[-1] == pytest.approx(direct[-1], abs=1e-12)
    np.testing.assert_allclose(op.state, _state_after([0.0, 20.0, 5.0, 16.0]), atol=1e-12)


def _state_after(points: list[float]) -> np.ndarray:
    op = PrandtlIshlinskii()
    op.process(segments(points, 300))
    return op.state


def test_asymptotic_slope_is_sum_of_weights() -> None:
    thr, w = (0.0, 1.0, 2.0), (0.3, 0.3, 0.4)
    op = PrandtlIshlinskii(HysteresisParams(thr, w))
    y = op.process(np.array([0.0, 10.0, 11.0]))
    assert y[2] - y[1] == pytest.approx(sum(w))


def test_state_carries_across_calls() -> None:
    u = segments([0.0, 10.0, -4.0, 6.0], 200)
    whole = PrandtlIshlinskii().process(u)
    op = PrandtlIshlinskii()
    parts = np.concatenate([op.process(u[:123]), op.process(u[123:400]), op.process(u[400:])])
    np.testing.assert_array_equal(whole, parts)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(thresholds_V=(0.0, -1.0), weights=(0.5, 0.5)), "thresholds_V"),
        (dict(thresholds_V=(1.0, 0.5), weights=(0.5, 0.5)), "increasing"),
        (dict(thresholds_V=(0.0, 1.0), weights=(0.5,)), "one weight per threshold"),
        (dict(thresholds_V=(0.0,), weights=(-1.0,)), "weights"),
        (dict(thresholds_V=(0.0,), weights=(0.0,)), "sum"),
        (dict(thresholds_V=(), weights=()), "non-empty"),
    ],
)
def test_bad_params(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        HysteresisParams(**kwargs)


def test_bad_input() -> None:
    with pytest.raises(ValueError, match="finite"):
        PrandtlIshlinskii().process(np.array([0.0, np.nan]))
