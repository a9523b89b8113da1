"""MIIC (Eq. 1-5) on known circular LTI plants: convergence, Theorem 1 floor and bounds, guards."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nbvs_ros.core.control.hold import hold_fit
from nbvs_ros.core.control.limits import Limits, LimitViolation
from nbvs_ros.core.control.miic import (
    IterationReport,
    MIICConfig,
    MIICDivergedError,
    MIICLearner,
    initial_input,
)
from nbvs_ros.core.control.tracking import tracking_errors
from nbvs_ros.core.control.trajectory import band_limited_white_noise

FS = 50_000.0
CUT = 4_500.0
G0_N_PER_V = 0.65e-9  # 10 nm/V piezo x 0.065 N/m cantilever


def resonant_plant(n: int, fs: float = FS) -> np.ndarray:
    """G(jw) on the rfft bins: 2nd-order (1 kHz, zeta 0.5: -3 dB ~1.3 kHz) x a lightly damped
    pole/zero pair at 2.9 kHz x a 20 us delay; DC gain G0 (N/V)."""
    s = 2j * np.pi * np.fft.rfftfreq(n, 1.0 / fs)
    w1, wz = 2 * np.pi * 1.0e3, 2 * np.pi * 2.9e3
    g = w1**2 / (s * s + 2 * 0.5 * w1 * s + w1**2)
    g = g * (s * s + 2 * 0.3 * wz * s + wz**2) / (s * s + 2 * 0.05 * wz * s + wz**2)
    return G0_N_PER_V * g * np.exp(-s * 20e-6)


class Plant:
    """z = irfft(G rfft(u - u_c)) + white noise (sigma N rms, fresh per run); records noise."""

    def __init__(
        self,
        G: np.ndarray,
        n: int,
        sigma_N: float = 0.0,
        u_c_V: float = 0.0,
        sign: float = 1.0,
        seed: int = 1,
    ) -> None:
        self.G, self.n, self.sigma, self.u_c, self.sign = G, n, sigma_N, u_c_V, sign
        self.rng = np.random.default_rng(seed)
        self.noises: list[np.ndarray] = []

    def __call__(self, u: np.ndarray) -> np.ndarray:
        z = self.sign * np.fft.irfft(self.G * np.fft.rfft(u - self.u_c), self.n)
        noise = self.sigma * self.rng.standard_normal(self.n)
        self.noises.append(noise)
        return z + noise


def learn(
    learner: MIICLearner, plant: Plant, u: np.ndarray, n_iter: int
) -> tuple[np.ndarray, list[IterationReport]]:
    reports = []
    for _ in range(n_iter):
        u_next, rep = learner.update(u, plant(u))
        reports.append(rep)
        if rep.stop:
            break
        u = u_next
    return u_next, reports


def zd_record(duration_s: float = 1.0) -> np.ndarray:
    return band_limited_white_noise(duration_s=duration_s)


NO_STOP = dict(target_e2_percent=0.0, min_relative_improvement=0.0, max_iterations=100)


# ------------------------------------------------------------------------- convergence


def test_noise_free_converges_to_machine_precision() -> None:
    zd = zd_record()
    n = zd.size
    G = resonant_plant(n)
    learner = MIICLearner(zd, MIICConfig(**NO_STOP), static_gain=G0_N_PER_V)
    _, reps = learn(learner, Plant(G, n), learner.initial_input(), 6)
    assert not learner.diverged  # round-off wiggles below divergence_floor_percent don't count
    e2 = [r.e2_percent for r in reps]
    # u_0 = z_d / G0 is far off (|G(4.5 kHz)| ~ 0.06 G0): large error, ratios clipped at 5
    assert e2[0] > 10 and reps[0].clipped_high_bins > 0
    # then geometric (here: finite-step, a ratio step on an LTI plant is exact) decrease
    assert all(b < a for a, b in zip(e2[:2], e2[1:3], strict=True))
    assert min(e2) < 1e-10
    assert min(r.einf_ac_percent for r in reps) < 1e-9


def test_converged_input_is_the_true_inverse_noise_free() -> None:
    zd = zd_record(0.5)
    n = zd.size
    G = resonant_plant(n)
    learner = MIICLearner(zd, MIICConfig(**NO_STOP), static_gain=G0_N_PER_V)
    u, _ = learn(learner, Plant(G, n), learner.initial_input(), 4)
    Zd = np.fft.rfft(zd)
    band = learner.band_mask
    u_d = np.zeros_like(Zd)
    u_d[band] = Zd[band] / G[band]
    u_d[0] = Zd[0] / G[0]
    U = np.fft.rfft(u)
    assert np.abs(U - u_d).max() <= 1e-10 * np.abs(u_d).max()


def test_noise_plateau_matches_theorem_1_floor() -> None:
    zd = band_limited_white_noise()  # the paper's record: 6 s at 50 kHz
    n = zd.size
    sigma = 0.01e-9  # 10 pN rms white noise, 2 % of the 0.5 nN excitation
    learner = MIICLearner(zd, MIICConfig(**NO_STOP), static_gain=G0_N_PER_V)
    _, reps = learn(learner, Plant(resonant_plant(n), n, sigma), learner.initial_input(), 6)
    f_in = learner.band_mask.sum() / (n / 2)
    # in band z_k - z_d ~ n_k - n_{k-1} (2 f_in sigma^2), out of band the noise (1 - f_in)
    floor = 100 * sigma * math.sqrt(1 + f_in) / np.sqrt(np.mean(zd**2))
    plateau = [r.e2_percent for r in reps[3:]]
    assert np.all(np.abs(np.array(plateau) / floor - 1) < 0.03)
    assert reps[-1].predicted_e2_floor_percent == pytest.approx(floor, rel=0.03)
    assert reps[-1].noise_rms == pytest.approx(sigma, rel=0.03)
    # the AC-referenced error is the same numerator over the fluctuating part
    zd_ac = zd - zd.mean()
    ratio = np.linalg.norm(zd) / np.linalg.norm(zd_ac)
    assert reps[-1].e2_ac_percent == pytest.approx(reps[-1].e2_percent * ratio, rel=1e-12)
    assert reps[-1].held_bins == 0  # NSR << 1/2: nothing held
    # the same floor as an AC-part E2: over the rms of z_d - mean(z_d)
    floor_ac = 100 * sigma * math.sqrt(1 + f_in) / np.std(zd)
    assert reps[-1].predicted_e2_ac_floor_percent == pytest.approx(floor_ac, rel=0.03)
    assert np.all(np.abs(np.array([r.e2_ac_percent for r in reps[3:]]) / floor_ac - 1) < 0.03)


def test_input_within_theorem_1_bounds() -> None:
    """Eq. 3-4 with eps(w) = max_k |z_{k,n}(w) / z_d(w)| (Eq. 5), per in-band bin."""
    zd = zd_record()
    n = zd.size
    G = resonant_plant(n)
    plant = Plant(G, n, sigma_N=0.05e-9, seed=5)  # NSR ~ 4 % rms per bin, max ~ 17 %
    learner = MIICLearner(zd, MIICConfig(**NO_STOP), static_gain=G0_N_PER_V)
    u, reps = learn(learner, plant, learner.initial_input(), 12)
    band = learner.band_mask
    Zd = np.fft.rfft(zd)[band]
    N = np.abs(np.array([np.fft.rfft(x)[band] for x in plant.noises]))
    eps = N.max(axis=0) / np.abs(Zd)
    assert eps.max() < 0.5
    r = np.fft.rfft(u)[band] / (Zd / G[band])
    mag, phase = np.abs(r), np.abs(np.angle(r))
    assert np.all(mag >= 1 - eps)
    assert np.all(mag <= (1 - eps) / (1 - 2 * eps))
    assert np.all(phase <= np.arcsin(eps / (1 - eps)))
    # and the bounds are not vacuous: the typical deviation is ~ the typical NSR
    assert np.median(np.abs(r - 1)) < 2 * np.median(eps)


# ------------------------------------------------------------------------- stop metric


def _with_ac_error(zd: np.ndarray, e2_ac_percent: float, seed: int = 4) -> np.ndarray:
    """z_d plus zero-mean noise scaled so that ||z - z_d|| / ||z_d - mean|| = e2_ac_percent."""
    w = np.random.default_rng(seed).standard_normal(zd.size)
    w -= w.mean()
    return zd + w * (e2_ac_percent / 100 * np.linalg.norm(zd - zd.mean()) / np.linalg.norm(w))


def test_target_is_the_ac_part_e2_by_default() -> None:
    """3 % AC error is ~0.5 % whole-signal (3 nN preload, 0.5 nN rms): a 1 % target is not met
    on the AC part (the default), though the diluted whole-signal E2 would meet it."""
    zd = zd_record(0.2)
    u = initial_input(zd, G0_N_PER_V)
    z = _with_ac_error(zd, 3.0)
    e = z - zd
    e2_ac = 100 * np.sqrt(np.sum(e**2) / np.sum((zd - zd.mean()) ** 2))  # by hand
    e2_whole = 100 * np.sqrt(np.sum(e**2) / np.sum(zd**2))
    assert e2_ac == pytest.approx(3.0) and e2_whole < 1.0
    cfg = MIICConfig(target_e2_percent=1.0, min_relative_improvement=0.0)
    assert cfg.convergence_metric == "e2_ac"
    learner = MIICLearner(zd, cfg, static_gain=G0_N_PER_V)
    _, rep = learner.update(u, z)
    assert rep.e2_ac_percent == pytest.approx(e2_ac, rel=1e-12)
    assert rep.e2_percent == pytest.approx(e2_whole, rel=1e-12)
    assert not rep.converged and rep.stop_reason == ""
    _, rep = learner.update(u, _with_ac_error(zd, 0.9))
    assert rep.converged and rep.stop_reason == "target"
    # the whole-signal metric is still available, and stops at once on the diluted figure
    whole = MIICLearner(
        zd, MIICConfig(target_e2_percent=1.0, convergence_metric="e2"), static_gain=G0_N_PER_V
    )
    _, rep = whole.update(u, z)
    assert rep.converged and rep.stop_reason == "target"


def test_divergence_message_names_the_metric() -> None:
    zd = zd_record(0.2)
    u = initial_input(zd, G0_N_PER_V)
    bump = 1e-11 * np.sin(np.arange(zd.size))
    for metric, words in (("e2_ac", "AC-part E2"), ("e2", "whole-signal E2")):
        cfg = MIICConfig(**NO_STOP, convergence_metric=metric)
        learner = MIICLearner(zd, cfg, static_gain=G0_N_PER_V)
        for a in (3.0, 2.0, 2.5):
            learner.update(u, zd + a * bump)
        with pytest.raises(MIICDivergedError, match=f"MIIC diverged: {words} grew two") as info:
            learner.update(u, zd + 3.5 * bump)
        # the growth it quotes is the metric recomputed by hand
        h = info.value.history
        ref = np.linalg.norm(zd - zd.mean()) if metric == "e2_ac" else np.linalg.norm(zd)
        expect = [100 * np.linalg.norm(a * bump) / ref for a in (2.0, 2.5, 3.5)]
        got = [learner.metric_of(r) for r in h[1:]]
        np.testing.assert_allclose(got, expect, rtol=1e-9)


# ------------------------------------------------------------------------- DC / contact offset


def test_hold_fit_and_contact_offset_plant_converges() -> None:
    zd = zd_record()
    n = zd.size
    u_c = 20.0  # contact point far from piezo zero: z = g (u - u_c) + dynamics
    rng = np.random.default_rng(0)
    u_hold = np.repeat([u_c + 2.0, u_c + 6.0], 500)
    z_hold = G0_N_PER_V * (u_hold - u_c) + 0.01e-9 * rng.standard_normal(u_hold.size)
    gain, offset = hold_fit(u_hold, z_hold)
    assert gain == pytest.approx(G0_N_PER_V, rel=1e-3)
    assert offset == pytest.approx(u_c, abs=5e-3)

    plant = Plant(resonant_plant(n), n, sigma_N=0.01e-9, u_c_V=u_c)
    cfg = MIICConfig(target_e2_percent=2.5)  # AC-part E2; its noise floor here is ~2.2 %
    learner = MIICLearner(zd, cfg, static_gain=gain, contact_offset_V=offset)
    u0 = learner.initial_input()
    assert u0.mean() == pytest.approx(offset + zd.mean() / gain)
    u, reps = learn(learner, plant, u0, 8)
    assert all(r.dc_step == "secant" for r in reps)
    assert reps[-1].stop_reason == "target" and reps[-1].e2_ac_percent <= 2.5
    assert reps[-1].e2_percent < 0.4  # the whole-signal figure, diluted by the preload
    assert learner.best_input is not None
    assert np.mean(plant(learner.best_input)) == pytest.approx(zd.mean(), rel=1e-3)


def test_ratio_at_dc_diverges_with_large_contact_offset() -> None:
    """Why DC needs the secant: u <- u z_d/z has slope -u_c g / z_d ~ -4.3 at the fixed point."""
    zd = zd_record()
    n = zd.size
    u_c = 20.0
    plant = Plant(resonant_plant(n), n, sigma_N=0.01e-9, u_c_V=u_c)
    learner = MIICLearner(
        zd, MIICConfig(dc_mode="ratio"), static_gain=G0_N_PER_V, contact_offset_V=u_c - 0.1
    )
    with pytest.raises(MIICDivergedError, match="grew two iterations in a row") as info:
        learn(learner, plant, learner.initial_input(), 10)
    assert info.value.report.diverged and info.value.report.stop_reason == "diverged"
    assert learner.diverged and len(info.value.history) >= 3


def test_wrong_sign_gain_divergence_flagged() -> None:
    """Sensor polarity flipped (z = -G u) but a positive static gain: the DC secant walks away."""
    zd = zd_record(0.5)
    n = zd.size
    plant = Plant(resonant_plant(n), n, sigma_N=0.01e-9, sign=-1.0)
    learner = MIICLearner(zd, MIICConfig(raise_on_divergence=False), static_gain=G0_N_PER_V)
    _, reps = learn(learner, plant, learner.initial_input(), 10)
    assert reps[-1].diverged and reps[-1].stop
    e2 = [r.e2_percent for r in reps]
    assert e2[-1] > e2[-2] > e2[-3]


def test_divergence_detector_on_synthetic_error_sequence() -> None:
    zd = zd_record(0.2)
    learner = MIICLearner(zd, MIICConfig(**NO_STOP), static_gain=G0_N_PER_V)
    u = learner.initial_input()
    bump = 1e-11 * np.sin(np.arange(zd.size))
    learner.update(u, zd + 3 * bump)
    learner.update(u, zd + 2 * bump)  # improving
    learner.update(u, zd + 2.5 * bump)  # growing once: not yet divergence
    with pytest.raises(MIICDivergedError):
        learner.update(u, zd + 3.5 * bump)  # growing twice in a row


# ------------------------------------------------------------------------- guards


def test_notch_bins_are_held_not_blown_up() -> None:
    zd = zd_record()
    n = zd.size
    G = resonant_plant(n)
    f = np.fft.rfftfreq(n, 1 / FS)
    notch = (f >= 2_000.0) & (f < 2_050.0)  # plant has (exactly) zero gain here
    G[notch] = 0.0
    n_notch = int(notch.sum())
    U0_notch = None

    # pure hold (max_noise_probes=0: a noise-dominated bin keeps u_{k-1}):
    # u stays exactly u_0 at the notch
    learner = MIICLearner(zd, MIICConfig(**NO_STOP, max_noise_probes=0), static_gain=G0_N_PER_V)
    u0 = learner.initial_input()
    U0_notch = np.fft.rfft(u0)[notch]
    u, reps = learn(learner, Plant(G, n, sigma_N=0.01e-9), u0, 6)
    assert all(n_notch <= r.held_bins <= n_notch + 5 for r in reps)
    assert all(r.probed_bins == 0 for r in reps)
    np.testing.assert_allclose(np.fft.rfft(u)[notch], U0_notch, rtol=1e-9)
    # the rest of the band still converges: floor = noise (Theorem 1) + the untrackable notch
    zd_notch = np.fft.irfft(np.where(notch, np.fft.rfft(zd), 0), n)
    f_in = learner.band_mask.sum() / (n / 2)
    floor = np.sqrt(np.linalg.norm(zd_notch) ** 2 + (1 + f_in) * n * 0.01e-9**2)
    assert reps[-1].e2_percent == pytest.approx(100 * floor / np.linalg.norm(zd), rel=0.05)

    # default: two clipped probes (<= 5x each), then held: bounded by 25 |u_0|, never 5^k
    learner = MIICLearner(zd, MIICConfig(**NO_STOP), static_gain=G0_N_PER_V)
    u, reps = learn(learner, Plant(G, n, sigma_N=0.01e-9), u0, 6)
    assert reps[0].probed_bins >= n_notch and reps[1].probed_bins >= n_notch
    assert all(n_notch <= r.held_bins <= n_notch + 5 for r in reps[2:])
    assert np.all(np.abs(np.fft.rfft(u)[notch]) <= 25.0001 * np.abs(U0_notch))

    # noise-free with an exact zero: |z| = 0 is always held (no probe, no division by 0)
    learner = MIICLearner(zd, MIICConfig(**NO_STOP), static_gain=G0_N_PER_V)
    u, reps = learn(learner, Plant(G, n), u0, 4)
    assert all(r.held_bins >= n_notch for r in reps)
    np.testing.assert_allclose(np.fft.rfft(u)[notch], U0_notch, rtol=1e-9)


def test_probes_avoid_the_hold_deadlock_at_rolled_off_bins() -> None:
    """|z_0| near the noise only because u_0 is too small (plant roll-off): a pure hold never
    learns those bins; the bounded probes get them out of the noise and MIIC converges."""
    zd = zd_record()
    n = zd.size
    G = resonant_plant(n)
    sigma = 0.05e-9
    results = {}
    for probes in (0, 2):
        cfg = MIICConfig(**NO_STOP, max_noise_probes=probes)
        learner = MIICLearner(zd, cfg, static_gain=G0_N_PER_V)
        _, reps = learn(learner, Plant(G, n, sigma_N=sigma, seed=3), learner.initial_input(), 8)
        results[probes] = reps
    assert results[0][-1].held_bins > 100  # stuck
    assert results[2][-1].held_bins == 0 and results[2][0].probed_bins > 100
    assert results[2][-1].e2_percent < 0.5 * results[0][-1].e2_percent
    assert results[2][-1].e2_percent == pytest.approx(
        results[2][-1].predicted_e2_floor_percent, rel=0.05
    )


def test_clipping_keeps_phase() -> None:
    n = 4_096
    fs = 4_096.0
    f = np.fft.rfftfreq(n, 1 / fs)
    rng = np.random.default_rng(2)
    Zd = np.zeros(f.size, complex)
    band = (f > 0) & (f <= 1_000)
    Zd[band] = np.exp(2j * np.pi * rng.random(band.sum()))
    Zd[0] = 10 * n
    zd = np.fft.irfft(Zd, n)
    # a plant with gain 0.05 (needs x20) at some bins, 10 (needs x0.1) at others, phase -60 deg
    G = np.ones(f.size, complex)
    G[(f > 100) & (f <= 200)] = 0.05 * np.exp(-1j * np.pi / 3)
    G[(f > 300) & (f <= 350)] = 10.0 * np.exp(-1j * np.pi / 3)
    cfg = MIICConfig(cutoff_Hz=1_000, sample_rate_Hz=fs, **NO_STOP)
    learner = MIICLearner(zd, cfg, static_gain=1.0)
    u0 = learner.initial_input()
    z0 = np.fft.irfft(G * np.fft.rfft(u0), n)
    u1, rep = learner.update(u0, z0)
    with np.errstate(invalid="ignore", divide="ignore"):  # bins above the cutoff are 0 / 0
        ratio = np.fft.rfft(u1) / np.fft.rfft(u0)
    hi = (f > 100) & (f <= 200)
    lo = (f > 300) & (f <= 350)
    assert rep.clipped_high_bins == hi.sum() and rep.clipped_low_bins == lo.sum()
    assert rep.guarded_bins == hi.sum() + lo.sum() and rep.held_bins == 0
    np.testing.assert_allclose(np.abs(ratio[hi]), 5.0, rtol=1e-9)
    np.testing.assert_allclose(np.abs(ratio[lo]), 0.2, rtol=1e-9)
    np.testing.assert_allclose(np.angle(ratio[hi | lo]), np.pi / 3, atol=1e-9)  # = angle 1/G
    other = band & ~hi & ~lo
    np.testing.assert_allclose(ratio[other], 1.0, rtol=1e-9)
    assert np.abs(np.fft.rfft(u1)[f > 1_000]).max() < 1e-9  # zero above the cutoff


def test_zero_desired_bins_and_output_prediction() -> None:
    n, fs = 8_192, 8_192.0
    f = np.fft.rfftfreq(n, 1 / fs)
    Zd = np.zeros(f.size, complex)
    tones = np.array([50, 120, 333, 800])
    Zd[tones] = n * 0.1
    Zd[0] = n * 1.0
    zd = np.fft.irfft(Zd, n)
    G = 2.0 / (1 + 1j * f / 300.0)
    cfg = MIICConfig(cutoff_Hz=1_000, sample_rate_Hz=fs, **NO_STOP)
    learner = MIICLearner(zd, cfg, static_gain=2.0)
    u0 = learner.initial_input()
    u1, rep = learner.update(u0, np.fft.irfft(G * np.fft.rfft(u0), n))
    assert rep.zero_desired_bins == learner.band_mask.sum() - tones.size
    np.testing.assert_allclose(learner.predict_output(u1), zd, atol=1e-9)
    z1 = np.fft.irfft(G * np.fft.rfft(u1), n)
    assert tracking_errors(z1, zd).e2_percent < 1e-9


# ------------------------------------------------------------------------- limits


def test_learner_limits() -> None:
    zd = zd_record(0.2)
    n = zd.size
    G = resonant_plant(n)
    plant = Plant(G, n)
    lim = Limits(v_min_V=-50.0, v_max_V=5.0, force_max_N=10e-9)
    learner = MIICLearner(zd, MIICConfig(limits=lim), static_gain=G0_N_PER_V)
    with pytest.raises(LimitViolation) as info:  # u_0 ~ 4.6 +- 0.8 V, then peaks beyond 5 V
        learn(learner, plant, learner.initial_input(), 3)
    assert info.value.limit == "v_max_V"
    lim = Limits(v_min_V=-20.0, v_max_V=20.0, force_max_N=4e-9)
    learner = MIICLearner(zd, MIICConfig(limits=lim), static_gain=G0_N_PER_V)
    with pytest.raises(LimitViolation, match="predicted force"):
        learn(learner, plant, learner.initial_input(), 3)


def test_validation() -> None:
    zd = zd_record(0.2)
    with pytest.raises(ValueError, match=r"cutoff_Hz = 30000 Hz is out of range \(0, 25000\)"):
        MIICConfig(cutoff_Hz=30_000)
    with pytest.raises(ValueError, match="ratio clip"):
        MIICConfig(ratio_min=2.0)
    with pytest.raises(ValueError, match="dc_mode = 'secant' needs static_gain"):
        MIICLearner(zd, MIICConfig(dc_mode="secant"))
    with pytest.raises(ValueError, match="initial_input needs static_gain"):
        MIICLearner(zd).initial_input()
    learner = MIICLearner(zd, static_gain=G0_N_PER_V)
    with pytest.raises(ValueError, match="u_prev has 3 samples but z_d has 10000"):
        learner.update(np.zeros(3), zd)
    with pytest.raises(ValueError, match="static_gain = 0"):
        initial_input(zd, 0.0)
