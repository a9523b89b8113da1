"""z dynamics: exact ZOH against closed-form continuous responses and scipy's lsim."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from nbvs_ros.core.physics.hysteresis import HysteresisParams
from nbvs_ros.core.physics.plant import PlantConfig, PlantSimulator
from nbvs_ros.core.physics.zdynamics import ZDynamics, ZMode

FS = 50_000.0


def free_air_plant(M: int = 8, dyn: ZDynamics | None = None) -> PlantSimulator:
    """No hysteresis, surface 1 m away (never touched), no noise: z_piezo_m is G(s) u."""
    cfg = PlantConfig(
        oversampling=M,
        hysteresis=HysteresisParams.none(),
        z_dynamics=dyn or ZDynamics(),
        noise_V_rms=0.0,
        surface_position_m=1.0,
    )
    return PlantSimulator(cfg, "hard")


def mode_step(t: np.ndarray, f_Hz: float, zeta: float) -> np.ndarray:
    """Closed-form unit-step response of w^2 / (s^2 + 2 zeta w s + w^2), zeta < 1."""
    w = 2 * np.pi * f_Hz
    wd = w * np.sqrt(1 - zeta**2)
    c = zeta / np.sqrt(1 - zeta**2)
    return 1 - np.exp(-zeta * w * t) * (np.cos(wd * t) + c * np.sin(wd * t))


def test_dc_gain_is_10_nm_per_V() -> None:
    dyn = ZDynamics()
    assert abs(dyn.frequency_response(0.0)) == pytest.approx(10e-9, rel=1e-12)
    plant = free_air_plant()
    assert plant.dc_gain_m_per_V == pytest.approx(10e-9)
    z = plant.process(np.full(20_000, 3.0), return_internals=True).z_piezo_m
    assert z[-1] == pytest.approx(30e-9, rel=1e-9)


def test_bandwidth_and_peaks_match_fig5() -> None:
    dyn = ZDynamics()
    assert dyn.bandwidth_Hz() == pytest.approx(1270.0, rel=0.05)  # paper: 1.27 kHz
    f = np.linspace(200.0, 5000.0, 200_001)
    mag = np.abs(dyn.frequency_response(f))
    peaks = f[1:-1][(mag[1:-1] > mag[:-2]) & (mag[1:-1] > mag[2:])]
    for target in (1400.0, 2900.0):
        assert np.min(np.abs(peaks - target)) / target < 0.03, (target, peaks)
    # the bandwidth is below the 1.4 kHz peak, i.e. the first -3 dB crossing
    assert np.all(np.abs(dyn.frequency_response(np.linspace(0, 1260, 500))) > 10e-9 / np.sqrt(2))


@pytest.mark.parametrize("M", [1, 8])
def test_step_response_exact_at_sample_instants(M: int) -> None:
    dyn = ZDynamics()
    n = 2000
    z = free_air_plant(M, dyn).process(np.full(n, 1.0), return_internals=True).z_piezo_m
    t = np.arange(n) / FS  # sample k is the state at t_k, the step acts from t_0
    g = dyn.normalised_weights
    truth = 10e-9 * sum(
        gi * mode_step(t, m.frequency_Hz, m.damping_ratio)
        for gi, m in zip(g, dyn.modes, strict=True)
    )
    np.testing.assert_allclose(z, truth, rtol=0, atol=1e-12 * 10e-9)


def test_random_zoh_input_matches_scipy_lsim() -> None:
    dyn = ZDynamics()
    rng = np.random.default_rng(3)
    u = rng.normal(0.0, 2.0, 5000)
    z = free_air_plant(8, dyn).process(u, return_internals=True).z_piezo_m
    t = np.arange(u.size) / FS
    truth = np.zeros_like(u)
    for gi, m in zip(dyn.normalised_weights, dyn.modes, strict=True):
        w = 2 * np.pi * m.frequency_Hz
        sys = signal.lti([10e-9 * gi * w * w], [1.0, 2 * m.damping_ratio * w, w * w])
        _, y, _ = signal.lsim(sys, u, t, interp=False)
        truth += y
    np.testing.assert_allclose(z, truth, rtol=0, atol=1e-9 * np.max(np.abs(truth)))


def test_discretisation_matches_cont2discrete() -> None:
    dyn = ZDynamics()
    dt = 1 / (8 * FS)
    Ad, Bd = dyn.discretize_zoh(dt)
    for i, (A, B) in enumerate(dyn.continuous_modes()):
        Ad2, Bd2, *_ = signal.cont2discrete((A, B[:, None], np.eye(2), np.zeros((2, 1))), dt, "zoh")
        np.testing.assert_allclose(Ad[i], Ad2, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(Bd[i], Bd2[:, 0], rtol=1e-10, atol=1e-30)


def test_sinusoidal_steady_state_matches_frequency_response() -> None:
    dyn = ZDynamics()
    f0 = 1000.0  # 50 samples per period
    n = 50 * 400
    k = np.arange(n)
    u = np.sin(2 * np.pi * f0 * k / FS)
    z = free_air_plant(8, dyn).process(u, return_internals=True).z_piezo_m[-50 * 100 :]
    Z = np.fft.rfft(z)[100] / (50 * 100 / 2)
    U = -1j  # rfft bin of sin(w t) normalised by n/2
    # the held input u[k] over [t_k, t_k+1) equals the sine convolved with a dt-wide box:
    # gain sinc(f dt) and delay dt/2 (aliases of G above 25 kHz are < 1e-3 here)
    dt = 1 / FS
    expected = dyn.frequency_response(f0) * np.sinc(f0 * dt) * np.exp(-1j * np.pi * f0 * dt)
    assert abs(Z / U / expected - 1) < 2e-3


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(dc_gain_m_per_V=0.0), "dc_gain_m_per_V"),
        (dict(modes=()), "at least one mode"),
        (dict(modes=(ZMode(0.0, 1000.0, 0.5),)), "sum to > 0"),
    ],
)
def test_bad_dynamics(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        ZDynamics(**kwargs)


@pytest.mark.parametrize(
    ("args", "match"),
    [((1.0, -5.0, 0.1), "frequency_Hz"), ((1.0, 1000.0, 0.0), "damping_ratio")],
)
def test_bad_mode(args: tuple, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        ZMode(*args)
