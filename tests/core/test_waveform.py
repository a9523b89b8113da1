"""Run composition: ramp, cyclic pre-roll, record; ramp-down; input validation."""

from __future__ import annotations

import numpy as np
import pytest

from nbvs_ros.core.model.waveform import compose_run, ramp_down

FS = 50_000.0


def test_composition_layout() -> None:
    w = 20.0 + np.sin(np.linspace(0, 40 * np.pi, 100_000, endpoint=False))
    run = compose_run(w, FS, preroll_s=1.0, ramp_s=0.1)
    assert run.n_ramp == 5000 and run.n_preroll == 50_000 and run.n_record == 100_000
    assert run.samples_V.size == 155_000
    assert np.array_equal(run.record_V, w)
    pre = run.samples_V[run.n_ramp : run.record.start]
    assert np.array_equal(pre, w[-50_000:])  # the last second of the waveform
    assert run.duration_s == pytest.approx(3.1)


def test_ramp_is_smooth_from_zero_to_first_preroll_sample() -> None:
    w = np.linspace(5.0, 25.0, 60_000)
    run = compose_run(w, FS, preroll_s=1.0, ramp_s=0.1)
    ramp = run.samples_V[: run.n_ramp + 1]
    assert ramp[0] == 0.0
    assert ramp[-1] == w[-50_000]
    assert np.all(np.diff(ramp) >= 0)
    # raised cosine: slope vanishes at both ends, peak slope pi/2 * target / n
    step = np.diff(ramp)
    assert step.max() == pytest.approx(np.pi / 2 * w[-50_000] / run.n_ramp, rel=1e-3)
    assert step[0] < 1e-3 * step.max()


def test_no_preroll_and_no_ramp() -> None:
    w = np.array([1.0, 2.0, 3.0])
    run = compose_run(w, FS, preroll_s=0.0, ramp_s=0.0)
    assert np.array_equal(run.samples_V, w)
    run = compose_run(w, FS, preroll_s=0.0, ramp_s=1e-4)
    assert run.samples_V[0] == 0.0 and run.samples_V[run.n_ramp] == 1.0


def test_ramp_down_ends_at_zero() -> None:
    r = ramp_down(17.0, FS, 0.1)
    assert r.size == 5000 and r[-1] == 0.0
    assert np.all(np.diff(np.concatenate([[17.0], r])) <= 0)
    assert 17.0 - r[0] < 1e-4


@pytest.mark.parametrize(
    ("waveform", "kwargs", "match"),
    [
        (np.zeros((3, 2)), {}, "1-D"),
        (np.zeros(0), {}, "empty"),
        (np.array([0.0, np.nan, 1.0]), {}, "non-finite.*index 1"),
        (np.zeros(10), dict(preroll_s=1.0), "longer than the waveform"),
        (np.zeros(10), dict(preroll_s=-1.0), "preroll_s"),
        (np.zeros(10), dict(ramp_s=float("nan")), "ramp_s"),
        (np.zeros(10), dict(sample_rate_Hz=0.0), "sample_rate_Hz"),
    ],
)
def test_bad_inputs(waveform: np.ndarray, kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        compose_run(waveform, **kwargs)


def test_ramp_down_bad_inputs() -> None:
    with pytest.raises(ValueError, match="last_V"):
        ramp_down(float("nan"))
    with pytest.raises(ValueError, match="ramp_s"):
        ramp_down(1.0, ramp_s=-0.1)
