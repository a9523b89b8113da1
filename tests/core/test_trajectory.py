"""Desired trajectories: exact band limit, exact rms, periodicity, preload rule, validation."""

from __future__ import annotations

import numpy as np
import pytest

from nbvs_ros.core.control.trajectory import (
    Trajectory,
    band_limited_white_noise,
    log_chirp,
    make_trajectory,
    multisine,
    record_frequencies_Hz,
)

FS = 50_000.0
CUT = 4_500.0
RMS = 0.5e-9
PRELOAD = 3e-9


def _spectrum(x: np.ndarray, fs: float = FS) -> tuple[np.ndarray, np.ndarray]:
    return record_frequencies_Hz(x.size, fs), np.fft.rfft(x)


GENERATORS = [
    ("flat", lambda **k: band_limited_white_noise(bins="flat", **k)),
    ("gaussian", lambda **k: band_limited_white_noise(bins="gaussian", **k)),
    ("multisine", lambda **k: multisine(**k)),
    ("multisine_lin", lambda **k: multisine(spacing="linear", **k)),
    ("log_chirp", lambda **k: log_chirp(**k)),
]


@pytest.mark.parametrize("name,gen", GENERATORS, ids=[g[0] for g in GENERATORS])
def test_zero_above_cutoff_exact_rms_preload(name: str, gen) -> None:
    x = gen(cutoff_Hz=CUT, duration_s=1.0, sample_rate_Hz=FS, rms_N=RMS, preload_N=PRELOAD)
    assert x.size == 50_000
    f, X = _spectrum(x)
    in_band = np.abs(X[(f > 0) & (f <= CUT)]).max()
    # exactly zero above the cutoff up to floating-point round-off of irfft/rfft
    assert np.abs(X[f > CUT]).max() <= 1e-13 * in_band
    assert x.std() == pytest.approx(RMS, rel=1e-12)
    assert x.mean() == pytest.approx(PRELOAD, rel=1e-12)
    assert x.min() > 0


def test_defaults_are_the_paper_record() -> None:
    x = band_limited_white_noise()
    assert x.size == 300_000  # 6 s at 50 kHz
    f, X = _spectrum(x)
    assert np.abs(X[f > 4_500.0]).max() <= 1e-13 * np.abs(X[1:]).max()
    assert x.std() == pytest.approx(0.5e-9, rel=1e-12)
    assert x.mean() == pytest.approx(3e-9, rel=1e-12)


def test_flat_bins_have_a_white_periodogram() -> None:
    x = band_limited_white_noise(duration_s=1.0)
    f, X = _spectrum(x)
    mag = np.abs(X[(f > 0) & (f <= CUT)])
    assert mag.std() / mag.mean() < 1e-12
    assert abs(X[0] / x.size - PRELOAD) < 1e-12 * PRELOAD


def test_periodic_no_seam() -> None:
    for x in (band_limited_white_noise(duration_s=1.0), log_chirp(duration_s=1.0)):
        # the wrap-around step is an ordinary step of the band-limited signal
        assert abs(x[0] - x[-1]) <= np.abs(np.diff(x)).max()
        # a circular shift by one record is the identity of the periodic extension: the
        # rfft-domain construction means interpolating at t = T gives back x[0]
        X = np.fft.rfft(x)
        n = x.size
        k = np.arange(X.size)
        w = np.full(X.size, 2.0)
        w[0] = 1.0
        if n % 2 == 0:
            w[-1] = 1.0
        x_at_T = np.real(np.sum(w * X * np.exp(2j * np.pi * k * n / n))) / n
        assert x_at_T == pytest.approx(x[0], rel=1e-9)


def test_seed_determinism() -> None:
    a = band_limited_white_noise(duration_s=0.5, seed=7)
    b = band_limited_white_noise(duration_s=0.5, seed=7)
    c = band_limited_white_noise(duration_s=0.5, seed=8)
    assert np.array_equal(a, b)
    assert np.abs(a - c).max() > 0.1 * RMS
    g1 = band_limited_white_noise(duration_s=0.5, seed=7, bins="gaussian")
    g2 = band_limited_white_noise(duration_s=0.5, seed=7, bins="gaussian")
    assert np.array_equal(g1, g2)


def test_preload_rule() -> None:
    with pytest.raises(ValueError, match=r"preload_N = 2e-09 N .*raise preload_N to >= 2\.5e-09"):
        band_limited_white_noise(duration_s=0.5, rms_N=0.5e-9, preload_N=2e-9)
    # exactly 5 x rms is allowed
    x = band_limited_white_noise(duration_s=0.5, rms_N=0.5e-9, preload_N=2.5e-9)
    assert x.min() > 0


def test_force_must_stay_positive() -> None:
    # a log-spaced multisine has a crest factor > 5: at preload = 5 rms it would reach 0
    with pytest.raises(ValueError, match=r"min\(force\) = .* at sample \d+ .*raise preload_N"):
        multisine(duration_s=6.0, rms_N=1e-9, preload_N=5e-9, n_tones=200, spacing="log")


def test_multisine_tones_on_bins_and_schroeder() -> None:
    tr = make_trajectory("multisine", duration_s=1.0, n_tones=50, spacing="linear")
    f, X = _spectrum(tr.samples)
    lines = np.flatnonzero(np.abs(X[1:]) > 1e-9 * np.abs(X[1:]).max()) + 1
    assert lines.size == tr.parameters["n_tones_actual"] == 50
    assert f[lines].min() >= 10.0 and f[lines].max() <= CUT
    mags = np.abs(X[lines])
    assert mags.std() / mags.mean() < 1e-12  # equal amplitudes
    # Schroeder phases: lower crest factor than random phases on the same lines
    rng = np.random.default_rng(0)
    crest_random = []
    for _ in range(20):
        rnd = np.zeros_like(X)
        rnd[lines] = np.exp(2j * np.pi * rng.random(lines.size))
        x_rnd = np.fft.irfft(rnd, tr.n_samples)
        crest_random.append(np.abs(x_rnd).max() / x_rnd.std())
    ac = tr.samples - tr.samples.mean()
    assert np.abs(ac).max() / ac.std() < np.median(crest_random)


def test_log_chirp_band() -> None:
    x = log_chirp(duration_s=1.0, f0_Hz=100.0, f1_Hz=2_000.0)
    f, X = _spectrum(x)
    p = np.abs(X) ** 2
    assert p[(f >= 100) & (f <= 2_000)].sum() > 0.95 * p[1:].sum()
    with pytest.raises(ValueError, match="f1_Hz = 5000 Hz is out of range"):
        log_chirp(duration_s=1.0, f1_Hz=5_000.0)


def test_make_trajectory_roundtrip_and_container() -> None:
    tr = make_trajectory("blwn", duration_s=0.5, seed=3, rms_N=None)
    assert isinstance(tr, Trajectory)
    assert tr.kind == "white_noise"
    assert tr.parameters["rms_N"] == 0.5e-9  # None -> default
    assert tr.n_samples == 25_000 and tr.duration_s == pytest.approx(0.5)
    assert tr.rms_N == pytest.approx(0.5e-9, rel=1e-12)
    assert tr.preload_N == pytest.approx(3e-9, rel=1e-12)
    assert tr.time_s[1] == pytest.approx(1 / FS)
    again = make_trajectory(tr.kind, **tr.parameters)
    assert np.array_equal(again.samples, tr.samples)
    ms = make_trajectory("multisine", duration_s=0.5)
    assert np.array_equal(make_trajectory("multisine", **ms.parameters).samples, ms.samples)


@pytest.mark.parametrize(
    "kwargs,pattern",
    [
        ({"cutoff_Hz": 30_000.0}, r"cutoff_Hz = 30000 Hz is out of range \(0, 25000\) Hz"),
        ({"cutoff_Hz": 25_000.0}, r"cutoff_Hz = 25000 Hz .*lower cutoff_Hz or raise"),
        ({"cutoff_Hz": 0.0}, r"cutoff_Hz = 0 Hz is out of range \(0, inf\)"),
        ({"cutoff_Hz": 0.1, "duration_s": 1.0}, r"cutoff_Hz = 0.1 Hz is below .*1 Hz"),
        ({"duration_s": -1.0}, r"duration_s = -1 s is out of range \(0, inf\)"),
        ({"duration_s": float("nan")}, r"duration_s = nan s is not finite"),
        ({"sample_rate_Hz": 0.0}, r"sample_rate_Hz = 0 Hz is out of range"),
        ({"duration_s": 1e-4}, r"= 5 samples is out of range \[64, inf\); lengthen duration_s"),
        ({"rms_N": 0.0}, r"rms_N = 0 N is out of range"),
        ({"rms_N": "big"}, r"rms_N = 'big' is not a number"),
        ({"seed": -1}, r"seed = -1 is out of range"),
        ({"seed": 1.5}, r"seed = 1.5 is out of range"),
        ({"bins": "pink"}, r"bins = 'pink' is not one of"),
    ],
)
def test_validation_messages(kwargs: dict, pattern: str) -> None:
    with pytest.raises(ValueError, match=pattern) as info:
        band_limited_white_noise(**kwargs)
    assert "\n" not in str(info.value)


def test_dispatcher_validation() -> None:
    with pytest.raises(ValueError, match=r"kind = 'pink' is not one of white_noise, multisine"):
        make_trajectory("pink")
    with pytest.raises(ValueError, match=r"parameter 'f0_Hz' is not accepted by kind"):
        make_trajectory("white_noise", f0_Hz=3.0)
    with pytest.raises(ValueError, match=r"f_min_Hz = 5000 Hz is out of range"):
        make_trajectory("multisine", f_min_Hz=5_000.0, f_max_Hz=4_000.0)
    with pytest.raises(ValueError, match=r"n_tones = 0 is out of range"):
        make_trajectory("multisine", n_tones=0)
    with pytest.raises(ValueError, match=r"spacing = 'cubic' is not one of"):
        make_trajectory("multisine", spacing="cubic")
