"""Force, indentation and the log-binned complex compliance (Eq. 6-9) against analytic truth.

``make_record`` is the independent synthetic ground truth used by the analysis tests: a
periodic band-limited white-noise force on a preload and the exact periodic-steady-state
Lee-Radok response h^{3/2} = C1 irfft(jwJ(jw) rfft(P)).
"""

from __future__ import annotations

import numpy as np
import pytest

from nbvs_ros.core.identification.compliance import (
    NegativeIndentationError,
    compliance_spectrum,
    force_from_deflection,
    indentation_from_deflections,
    three_halves_power,
)
from nbvs_ros.core.identification.prony_fit import fit_prony
from nbvs_ros.core.identification.static import self_consistent_static, static_offset_from_dc
from nbvs_ros.core.model.prony import PronySeries
from nbvs_ros.core.model.rig import TABLE_II_AVERAGE, Calibration, Tip
from nbvs_ros.core.physics.synthetic import synthetic_record

FS = 50_000.0
NOISE_V = 0.5e-3  # photodiode noise per run (V rms)


def make_record(
    series: PronySeries = TABLE_II_AVERAGE,
    *,
    fs: float = FS,
    duration_s: float = 6.0,
    cutoff_Hz: float = 4500.0,
    preload_N: float = 3e-9,
    rms_N: float = 0.5e-9,
    tip: Tip | None = None,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """Exact periodic force P (N) and absolute indentation h (m) for ``series``."""
    return synthetic_record(
        series,
        fs=fs,
        duration_s=duration_s,
        cutoff_Hz=cutoff_Hz,
        preload_N=preload_N,
        rms_N=rms_N,
        tip=tip,
        seed=seed,
    )


def make_deflections(
    p: np.ndarray,
    h: np.ndarray,
    cal: Calibration | None = None,
    noise_V: float = NOISE_V,
    seed: int = 1,
) -> tuple[np.ndarray, np.ndarray]:
    """Soft and hard deflections (V) giving P and h by Eq. 6-7, plus photodiode noise."""
    cal = cal or Calibration()
    rng = np.random.default_rng(seed)
    d_soft = p / (cal.spring_constant_N_per_m * cal.sensitivity_m_per_V)
    d_hard = d_soft + h / cal.sensitivity_m_per_V
    return (d_soft + rng.normal(0, noise_V, p.size), d_hard + rng.normal(0, noise_V, p.size))


@pytest.fixture(scope="module")
def record() -> tuple[np.ndarray, np.ndarray]:
    return make_record()


def test_eq6_eq7_round_trip(record):
    p, h = record
    cal = Calibration()
    ds, dh = make_deflections(p, h, cal, noise_V=0.0)
    np.testing.assert_allclose(force_from_deflection(ds, cal), p, rtol=1e-12)
    np.testing.assert_allclose(indentation_from_deflections(ds, dh, cal), h, rtol=1e-9)


def test_three_halves_rejects_or_clips_negative():
    h = np.array([4e-9, -1e-10, 1e-9, -2e-10])
    with pytest.raises(NegativeIndentationError, match="negative in 2 samples"):
        three_halves_power(h)
    h32, n = three_halves_power(h, negative="clip")
    assert n == 2
    np.testing.assert_allclose(h32, [4e-9**1.5, 0.0, 1e-9**1.5, 0.0])


def test_spectrum_noise_free_equals_group_average_of_truth(record):
    p, h = record
    tip = Tip()
    sp = compliance_spectrum(p, three_halves_power(h)[0], FS, tip.C1_per_sqrt_m)
    # raw per-bin ratio is exactly jwJ at the bin frequency (periodic steady state)
    truth_bins = TABLE_II_AVERAGE.scaled_complex(2 * np.pi * sp.bin_freq_Hz)
    np.testing.assert_allclose(sp.bin_value, truth_bins, rtol=1e-9)
    # H1 of a group = |X|^2-weighted average of the truth over its bins
    avg = np.bincount(sp.bin_group, sp.bin_power * truth_bins.real) + 1j * np.bincount(
        sp.bin_group, sp.bin_power * truth_bins.imag
    )
    avg /= np.bincount(sp.bin_group, sp.bin_power)
    np.testing.assert_allclose(sp.value, avg, rtol=1e-9)
    # and close to the truth at the group centre (binning bias < 0.1 %)
    np.testing.assert_allclose(sp.value, TABLE_II_AVERAGE.scaled_complex(sp.omega_rad_s), rtol=1e-3)
    # band: DC excluded, from 3 record bins to the cutoff, ~20 points per decade
    assert sp.bin_freq_Hz.min() == pytest.approx(3 * FS / p.size)
    assert sp.bin_freq_Hz.max() <= 4500.0
    decades = np.log10(4500.0 / (3 * FS / p.size))
    assert 0.8 * 20 * decades < len(sp) <= 20 * decades + 1
    assert np.all(np.diff(sp.freq_Hz) > 0)
    assert sp.n_spikes == 0
    assert sp.dc_value == pytest.approx(TABLE_II_AVERAGE.J0_per_Pa, rel=1e-9)
    assert np.all(sp.value.imag < 0)  # e^{-jwt}: loss part is -Im > 0


def test_variance_estimate_matches_actual_noise(record):
    p, h = record
    tip, cal = Tip(), Calibration()
    clean = compliance_spectrum(p, three_halves_power(h)[0], FS, tip.C1_per_sqrt_m)
    z2 = []
    for seed in range(3):
        ds, dh = make_deflections(p, h, cal, seed=10 + seed)
        F, Z = force_from_deflection(ds, cal), indentation_from_deflections(ds, dh, cal)
        sp = compliance_spectrum(F, three_halves_power(Z)[0], FS, tip.C1_per_sqrt_m)
        assert sp.n_spikes == 0
        z2.append(np.abs(sp.value - clean.value) ** 2 / sp.variance)
    z2 = np.concatenate(z2)
    assert 0.7 < z2.mean() < 1.4
    assert np.all(sp.weight == pytest.approx(2.0 / sp.variance))


def test_injected_spike_is_flagged_and_down_weighted(record):
    p, h = record
    tip = Tip()
    n = p.size
    f = np.fft.rfftfreq(n, 1 / FS)
    fr, Q = 1400.0, 100.0
    R = np.ones(f.size, complex)
    R[1:] += 0.5 / (1 + 1j * Q * (f[1:] / fr - fr / f[1:]))  # residual resonance
    h_sp = np.fft.irfft(np.fft.rfft(h**1.5) * R, n) ** (2.0 / 3.0)
    sp = compliance_spectrum(p, three_halves_power(h_sp)[0], FS, tip.C1_per_sqrt_m)
    assert 1 <= sp.n_spikes <= 6
    flagged = sp.freq_Hz[sp.spike]
    assert np.all(np.abs(np.log(flagged / fr)) < np.log(1.3))
    i = int(np.argmin(np.abs(sp.freq_Hz - fr)))
    assert sp.spike[i]
    assert sp.weight[i] < 1e-3 * 2.0 / sp.variance[i]


def test_static_offset_from_dc_is_exact(record):
    p, h = record
    C1 = Tip().C1_per_sqrt_m
    h_dyn = h - h.mean()
    h0 = static_offset_from_dc(h_dyn, p, C1, TABLE_II_AVERAGE.J0_per_Pa)
    assert h0 == pytest.approx(h.mean(), rel=1e-10)


def test_self_consistent_static_converges(record):
    p, h = record
    C1 = Tip().C1_per_sqrt_m
    offset = 0.8 * h.min()
    sol = self_consistent_static(
        h - offset, p, FS, C1, lambda s: fit_prony(s, order=4).series.J0_per_Pa
    )
    assert sol.converged
    assert sol.n_iterations <= 12
    assert sol.offset_m == pytest.approx(offset, rel=1e-6)
    assert sol.J0_per_Pa == pytest.approx(TABLE_II_AVERAGE.J0_per_Pa, rel=1e-5)
