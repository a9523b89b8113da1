"""Force, indentation and the frequency-scaled complex compliance (paper Eq. 6-9).

Pipeline (all SI):

* ``force_from_deflection``: F = K_t C_t d_S (Eq. 6), N.
* ``indentation_from_deflections``: Z_I = C_t (d_H - d_S) (Eq. 7), m.  Both deflection runs must
  be referenced to their own contact point, so Z_I is the *absolute* indentation h.
* ``indentation_power``: h^m (m^m) of the indenter's Lee-Radok exponent m (3/2 for the paper's
  spherical tip, ``three_halves_power``; 2 for a cone, 1 for a flat punch, :mod:`.indenter`).
  Negative indentation is physically impossible in contact; by default it is **rejected**
  (``NegativeIndentationError``) because clipping would silently bias the DC identity and the
  relaxed modulus.  ``negative='clip'`` clips to zero and reports the number of clipped
  samples instead.
* ``compliance_spectrum``: jw J(jw) = F[h^m] / (C F[P]) (Eq. 8 multiplied by jw; C = C1 of
  Eq. 9 for the spherical tip, the indenter's contact constant in general) as a cross-spectral
  H1 estimate sum(conj(X) Y) / sum(|X|^2) over rfft bins grouped in log-spaced frequency bins,
  with a per-point variance, spike flags and fit weights.
* The static indentation h0 when the contact points are unknown (DC identity
  mean(h^m) = C J0 mean(P)) is in :mod:`nbvs_ros.core.identification.static`.

Transform convention: numpy's rfft (kernel e^{-jwt}); the storage part is Re and the loss part
is -Im of jw J(jw).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ...errors import NbvsError
from ..model.rig import Calibration, Sampling

#: Record timing defaults; the single source is :mod:`nbvs_ros.core.model.rig`.
_SAMPLING = Sampling()

#: Number of central frequency moments stored per group (orders 0..N_MOMENTS-1).  The Prony
#: fit uses them to evaluate the model *averaged over the bins of each group* exactly (Taylor
#: series of 1/(1 + jw tau) about the group centre; the ratio is <= the relative group width).
N_MOMENTS = 9


class NegativeIndentationError(NbvsError, ValueError):
    """Raised when the indentation record has negative samples (tip not in contact)."""


@dataclass(frozen=True)
class ComplianceSpectrum:
    """Log-binned H1 estimate of the frequency-scaled complex compliance jw J(jw) (Eq. 8 x jw).

    X = F[P] and Y = F[h^m] with the indenter's exponent m and contact constant C
    (``contact_constant``, m^(m-2); C1 in m^-1/2 for the spherical tip, m = 3/2).

    Per group g (one point of the spectrum):

    * ``freq_Hz``: |X|^2-weighted mean frequency of the group's rfft bins (Hz).
    * ``value``: H1 = sum conj(X) Y / (C sum |X|^2) (1/Pa), X = F[P], Y = F[h^m].
    * ``n_bins``: number of rfft bins in the group.
    * ``variance``: E|value - true|^2 (1/Pa^2, complex variance; each of Re and Im carries half),
      from a local estimate of the residual noise spectrum (second differences of neighbouring
      bins that cancel any locally linear jw J) divided by sum |X|^2.
    * ``coherence``: |sum conj(X) Y|^2 / (sum |X|^2 sum |Y|^2) (1 for single-bin groups).
    * ``spike``: True where the point is far from a robust local trend (residual resonance).
    * ``spike_score``: |value - trend| / sqrt(variance + trend variance) (dimensionless).
    * ``weight``: weight of Re and of Im of the point in a least-squares fit, 2/variance times a
      down-weighting factor (k / score)^2 for spikes, so a spike counts no more than a k-sigma
      point (Pa^2).
    * ``freq_moments_Hz``: |X|^2-weighted central moments of the bin frequencies, orders
      0..N_MOMENTS-1 (Hz^m); moment 0 is 1 and moment 1 is 0.

    Raw per-bin data (for plotting): ``bin_freq_Hz``, ``bin_value`` (Y/(C X)), ``bin_power``
    (|X|^2, N^2) and ``bin_group`` (group index of the bin).
    ``dc_value`` is mean(h^m) / (C mean(P)) (1/Pa), the DC identity's estimate of J0
    (valid only if the static indentation is absolute); ``mean_force_N`` is mean(P) (N).
    """

    freq_Hz: NDArray[np.float64]
    value: NDArray[np.complex128]
    n_bins: NDArray[np.int64]
    variance: NDArray[np.float64]
    coherence: NDArray[np.float64]
    spike: NDArray[np.bool_]
    spike_score: NDArray[np.float64]
    weight: NDArray[np.float64]
    freq_moments_Hz: NDArray[np.float64]
    bin_freq_Hz: NDArray[np.float64]
    bin_value: NDArray[np.complex128]
    bin_power: NDArray[np.float64]
    bin_group: NDArray[np.int64]
    dc_value: float
    band_Hz: tuple[float, float]
    sample_rate_Hz: float
    n_samples: int
    contact_constant: float
    exponent: float = 1.5
    mean_force_N: float = float("nan")
    extra: dict = field(default_factory=dict, compare=False)

    @property
    def omega_rad_s(self) -> NDArray[np.float64]:
        """Group centre angular frequencies (rad/s)."""
        return 2.0 * np.pi * self.freq_Hz

    @property
    def stderr(self) -> NDArray[np.float64]:
        """Standard error of each of Re(value) and Im(value) (1/Pa)."""
        return np.sqrt(self.variance / 2.0)

    @property
    def n_spikes(self) -> int:
        return int(np.count_nonzero(self.spike))

    def __len__(self) -> int:
        return int(self.freq_Hz.size)


# --------------------------------------------------------------------------- Eq. 6, 7, h^m


def deflection_from_volts(defl_V: ArrayLike, calibration: Calibration) -> NDArray[np.float64]:
    """Cantilever deflection d = C_t V (m) from the photodiode deflection signal (V)."""
    return calibration.sensitivity_m_per_V * np.asarray(defl_V, dtype=float)


def force_from_deflection(defl_soft_V: ArrayLike, calibration: Calibration) -> NDArray[np.float64]:
    """Tip-sample force F = K_t C_t d_S (Eq. 6), N, from the soft-sample deflection (V)."""
    d = np.asarray(defl_soft_V, dtype=float)
    return calibration.spring_constant_N_per_m * calibration.sensitivity_m_per_V * d


def indentation_m(defl_soft_m: ArrayLike, defl_hard_m: ArrayLike) -> NDArray[np.float64]:
    """Indentation Z_I = d_H - d_S (Eq. 7), m, from deflections already in metres.

    Both runs play the same input, so the piezo travel cancels and what the hard reference
    deflects more is what the soft sample was indented.
    """
    ds = np.asarray(defl_soft_m, dtype=float)
    dh = np.asarray(defl_hard_m, dtype=float)
    if ds.shape != dh.shape:
        raise ValueError(
            f"deflection records differ in shape: soft {ds.shape}, hard {dh.shape}; replay "
            "the same learned input on the hard reference"
        )
    return dh - ds


def indentation_from_deflections(
    defl_soft_V: ArrayLike, defl_hard_V: ArrayLike, calibration: Calibration
) -> NDArray[np.float64]:
    """Indentation Z_I = C_t (d_H - d_S) (Eq. 7), m, from deflections (V) on hard and soft."""
    ds = np.asarray(defl_soft_V, dtype=float)
    dh = np.asarray(defl_hard_V, dtype=float)
    if ds.shape != dh.shape:
        raise ValueError(f"deflection records differ in shape: soft {ds.shape}, hard {dh.shape}")
    return calibration.sensitivity_m_per_V * (dh - ds)


def three_halves_power(
    indentation_m: ArrayLike, negative: str = "raise"
) -> tuple[NDArray[np.float64], int]:
    """h^{3/2} (m^{3/2}) of the spherical tip: ``indentation_power`` with m = 3/2."""
    return indentation_power(indentation_m, 1.5, negative)


def indentation_power(
    indentation_m: ArrayLike, exponent: float, negative: str = "raise"
) -> tuple[NDArray[np.float64], int]:
    """h^m (m^m) for the indenter's exponent m, and the number of clipped samples.

    ``negative='raise'`` (default) raises ``NegativeIndentationError`` on any h < 0;
    ``negative='clip'`` sets those samples to 0 and returns their count.
    """
    h = np.asarray(indentation_m, dtype=float)
    neg = h < 0
    n_neg = int(np.count_nonzero(neg))
    if n_neg:
        if negative == "raise":
            first = int(np.flatnonzero(neg)[0])
            raise NegativeIndentationError(
                f"indentation is negative in {n_neg} samples (first at index {first}, "
                f"{h[first]:.3g} m): reference both runs to their contact points or use the "
                "self-consistent static indentation"
            )
        if negative != "clip":
            raise ValueError(f"negative must be 'raise' or 'clip', got {negative!r}")
        h = np.where(neg, 0.0, h)
    return h**exponent, n_neg


# --------------------------------------------------------------------------- spectrum


def default_band(
    n_samples: int, sample_rate_Hz: float, cutoff_Hz: float = _SAMPLING.cutoff_Hz, min_bin: int = 3
) -> tuple[float, float]:
    """Default fit band (Hz): from ``min_bin`` record-resolution bins up to the cutoff."""
    df = sample_rate_Hz / n_samples
    return min_bin * df, float(min(cutoff_Hz, sample_rate_Hz / 2.0))


def _group_edges(f_lo: float, f_hi: float, per_decade: float) -> NDArray[np.float64]:
    n = max(1, int(np.ceil(np.log10(f_hi / f_lo) * per_decade - 1e-9)))
    return f_lo * (f_hi / f_lo) ** (np.arange(n + 1) / n)


def _noise_spectrum(
    X: NDArray[np.complex128], Y: NDArray[np.complex128], f: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per-triple numerator/denominator for the residual noise power E|Y - H X|^2 per bin.

    For three neighbouring bins the combination d = c . Y with c = X x (f X) (cross product)
    annihilates any H that is linear in f, so E|d|^2 = sigma^2 |c|^2.  Returns |d|^2 and |c|^2
    for the triples centred on bins 1..m-2.
    """
    x0, x1, x2 = X[:-2], X[1:-1], X[2:]
    f0, f1, f2 = f[:-2], f[1:-1], f[2:]
    c0 = x1 * x2 * (f2 - f1)
    c1 = x2 * x0 * (f0 - f2)
    c2 = x0 * x1 * (f1 - f0)
    d = c0 * Y[:-2] + c1 * Y[1:-1] + c2 * Y[2:]
    return np.abs(d) ** 2, np.abs(c0) ** 2 + np.abs(c1) ** 2 + np.abs(c2) ** 2


def detect_spikes(
    freq_Hz: ArrayLike,
    value: ArrayLike,
    variance: ArrayLike,
    *,
    half_window: int = 4,
    k: float = 5.0,
    rel_floor: float = 0.01,
) -> tuple[NDArray[np.bool_], NDArray[np.float64], NDArray[np.complex128]]:
    """Flag spikes: points far from a robust local trend in log-frequency.

    The trend at each point is a leave-one-out, bisquare-reweighted local quadratic in log10(f)
    through the ``half_window`` neighbours on each side (separately for Re and Im).  The score
    is |value - trend| / sqrt(variance + variance of the trend); its robust scale is the median
    absolute deviation (MAD) of the scores over its Gaussian expectation 0.8326, floored at 1.
    A point is a spike when its score exceeds ``k`` times that scale **and** its relative
    deviation |value - trend| / |trend| exceeds ``rel_floor`` (so tiny but statistically
    significant wiggles of very clean data are kept; at the band ends, where the trend is
    extrapolated, the floor is raised by the prediction's noise gain).
    Returns (flags, scores in units of the stated noise, trend).
    """
    f = np.asarray(freq_Hz, dtype=float)
    v = np.asarray(value, dtype=complex)
    var = np.asarray(variance, dtype=float)
    n = f.size
    trend = v.copy()
    var_trend = np.zeros(n)
    gain = np.ones(n)
    if n < 5:
        return np.zeros(n, bool), np.zeros(n), trend
    x = np.log10(f)
    for g in range(n):
        lo, hi = max(0, g - half_window), min(n, g + half_window + 1)
        # keep the window size near the ends
        if hi - lo < 2 * half_window + 1:
            if lo == 0:
                hi = min(n, 2 * half_window + 1)
            else:
                lo = max(0, n - 2 * half_window - 1)
        idx = np.array([i for i in range(lo, hi) if i != g])
        deg = 2 if idx.size >= 5 else 1
        xs = x[idx] - x[g]
        A = np.vander(xs, deg + 1, increasing=True)
        w = np.ones(idx.size)
        for _ in range(4):
            sw = np.sqrt(w)
            pinv = np.linalg.pinv(A * sw[:, None])
            coef_re = pinv @ (sw * v[idx].real)
            coef_im = pinv @ (sw * v[idx].imag)
            res = np.abs(A @ coef_re + 1j * (A @ coef_im) - v[idx])
            s = 6.0 * max(np.median(res), 1e-300)
            u = np.clip(res / s, 0.0, 1.0)
            w = (1.0 - u**2) ** 2 + 1e-12
        trend[g] = coef_re[0] + 1j * coef_im[0]
        a = pinv[0] * np.sqrt(w)  # prediction weights on v[idx]
        var_trend[g] = float(np.sum(a**2 * var[idx]))
        gain[g] = float(np.sqrt(np.sum(a**2)))
    dev = np.abs(v - trend)
    score = dev / np.sqrt(np.maximum(var + var_trend, 1e-300))
    # robust scale: the median absolute deviation from the trend, in units of its expected
    # value 0.8326 for circular complex Gaussian noise of the stated variance (floored at 1)
    scale = max(1.0, float(np.median(score)) / 0.8326)
    rel = dev / np.maximum(np.abs(trend), 1e-300)
    # extrapolated trends (band ends) are less certain: raise the floor by the noise gain of
    # the prediction relative to the typical interpolating one
    rel_thr = rel_floor * np.maximum(1.0, gain / np.median(gain))
    flags = (score > k * scale) & (rel > rel_thr)
    return flags, score, trend


def _band_bins(
    p: NDArray[np.float64],
    y: NDArray[np.float64],
    sample_rate_Hz: float,
    contact_constant: float,
    band_Hz: tuple[float, float],
    bins_per_decade: float,
) -> tuple[
    NDArray[np.complex128],
    NDArray[np.complex128],
    NDArray[np.float64],
    NDArray[np.float64],
    NDArray[np.intp],
]:
    """rfft bins of P and h^m/C in the band, grouped log-spaced: X, Y, f, |X|^2, group starts.

    Bins whose force power is negligible (e.g. guarded bins) carry no information and are
    dropped; groups left empty disappear.
    """
    n = p.size
    X = np.fft.rfft(p)
    Y = np.fft.rfft(y) / contact_constant
    f = np.fft.rfftfreq(n, 1.0 / sample_rate_Hz)
    tol = 1e-9 * (sample_rate_Hz / n)
    band = np.flatnonzero((f >= band_Hz[0] - tol) & (f <= band_Hz[1] + tol) & (f > 0))
    if band.size < 3:
        raise ValueError(
            f"only {band.size} frequency bins in {band_Hz[0]:.3g}..{band_Hz[1]:.3g} Hz: "
            "record too short for the band"
        )
    Xb, Yb, fb = X[band], Y[band], f[band]
    edges = _group_edges(fb[0], fb[-1] * (1 + 1e-12), bins_per_decade)
    gid = np.clip(np.searchsorted(edges, fb, side="right") - 1, 0, edges.size - 2)
    # drop bins whose force power is negligible (e.g. guarded bins): they carry no information
    pw = np.abs(Xb) ** 2
    keep = pw > 1e-20 * pw.max()
    Xb, Yb, fb, gid, pw = Xb[keep], Yb[keep], fb[keep], gid[keep], pw[keep]
    starts = np.flatnonzero(np.r_[True, np.diff(gid) != 0])
    return Xb, Yb, fb, pw, starts


def _group_noise_power(
    Xb: NDArray[np.complex128],
    Yb: NDArray[np.complex128],
    fb: NDArray[np.float64],
    starts: NDArray[np.intp],
    n_bins: NDArray[np.intp],
    min_noise_triples: int,
) -> NDArray[np.float64]:
    """Local residual-noise power sigma^2 per group, from at least ``min_noise_triples``
    triples of neighbouring bins centred on the group (:func:`_noise_spectrum`)."""
    num, den = _noise_spectrum(Xb, Yb, fb)
    cnum, cden = np.r_[0.0, np.cumsum(num)], np.r_[0.0, np.cumsum(den)]
    nt = num.size
    sigma2 = np.empty(starts.size)
    for g, (a, m) in enumerate(zip(starts.tolist(), n_bins.tolist(), strict=True)):
        lo, hi = a - 1, a + m - 1  # triples centred on bins a..a+m-1
        need = max(min_noise_triples, hi - lo)
        mid = 0.5 * (lo + hi)
        lo, hi = int(round(mid - need / 2)), int(round(mid + need / 2))
        lo, hi = max(0, lo), min(nt, hi)
        if hi - lo < need:
            lo, hi = (0, min(nt, need)) if lo == 0 else (max(0, nt - need), nt)
        sigma2[g] = (cnum[hi] - cnum[lo]) / max(cden[hi] - cden[lo], 1e-300)
    return sigma2


def _spike_weights(
    freq_Hz: NDArray[np.float64],
    value: NDArray[np.complex128],
    variance: NDArray[np.float64],
    detect: bool,
    half_window: int,
    spike_k: float,
    spike_rel_floor: float,
) -> tuple[NDArray[np.bool_], NDArray[np.float64], NDArray[np.float64]]:
    """Spike flags, scores and fit weights 2/variance, spikes down-weighted to ``spike_k``."""
    if detect:
        spike, score, _ = detect_spikes(
            freq_Hz, value, variance, half_window=half_window, k=spike_k, rel_floor=spike_rel_floor
        )
    else:
        spike, score = np.zeros(freq_Hz.size, bool), np.zeros(freq_Hz.size)
    factor = np.where(spike, (spike_k / np.maximum(score, spike_k)) ** 2, 1.0)
    weight = 2.0 / variance * factor
    return spike, score, weight


def compliance_spectrum(
    force_N: ArrayLike,
    h32: ArrayLike,
    sample_rate_Hz: float,
    contact_constant: float,
    *,
    exponent: float = 1.5,
    f_min_Hz: float | None = None,
    f_max_Hz: float = _SAMPLING.cutoff_Hz,
    bins_per_decade: float = 20.0,
    min_noise_triples: int = 64,
    spike_k: float = 5.0,
    spike_rel_floor: float = 0.01,
    spike_half_window: int = 4,
    detect: bool = True,
) -> ComplianceSpectrum:
    """Frequency-scaled complex compliance jw J(jw) = F[h^m] / (C F[P]) (Eq. 8 x jw, Eq. 9).

    ``force_N`` is P(t) (N), ``h32`` is h^m(t) (m^m; h^{3/2} for the spherical tip), both
    uniformly sampled at ``sample_rate_Hz`` over one period of the excitation;
    ``contact_constant`` is the indenter's C (m^(m-2); C1 for the spherical tip) and
    ``exponent`` its m, recorded with the spectrum.  The rfft bins with
    ``f_min_Hz <= f <= f_max_Hz`` (DC excluded; default f_min = 3 record-resolution bins) are
    grouped in log-spaced groups of ``bins_per_decade`` per decade (empty groups dropped) and
    each group gives one H1 estimate.  See ``ComplianceSpectrum`` for the outputs.
    """
    p = np.asarray(force_N, dtype=float)
    y = np.asarray(h32, dtype=float)
    if p.shape != y.shape or p.ndim != 1:
        raise ValueError(f"force and h^m must be 1-D of equal length, got {p.shape}, {y.shape}")
    n = p.size
    if f_min_Hz is None:
        f_min_Hz = default_band(n, sample_rate_Hz, f_max_Hz)[0]
    if not 0 < f_min_Hz < f_max_Hz:
        raise ValueError(f"empty band: f_min {f_min_Hz} Hz must be in (0, f_max = {f_max_Hz} Hz)")
    Xb, Yb, fb, pw, starts = _band_bins(
        p, y, sample_rate_Hz, contact_constant, (f_min_Hz, f_max_Hz), bins_per_decade
    )
    n_bins = np.diff(np.r_[starts, fb.size])
    group = np.repeat(np.arange(starts.size), n_bins)
    Sxx = np.add.reduceat(pw, starts)
    Sxy: NDArray[np.complex128] = np.add.reduceat(np.conj(Xb) * Yb, starts)
    Syy = np.add.reduceat(np.abs(Yb) ** 2, starts)
    value = Sxy / Sxx
    fc = np.add.reduceat(pw * fb, starts) / Sxx
    df = fb - fc[group]
    moments = np.empty((starts.size, N_MOMENTS))
    moments[:, 0] = 1.0
    for m in range(1, N_MOMENTS):
        moments[:, m] = np.add.reduceat(pw * df**m, starts) / Sxx
    coherence = np.abs(Sxy) ** 2 / np.maximum(Sxx * Syy, 1e-300)

    sigma2 = _group_noise_power(Xb, Yb, fb, starts, n_bins, min_noise_triples)
    variance = sigma2 / Sxx
    variance = np.maximum(variance, (1e-12 * np.abs(value)) ** 2 + 1e-300)

    spike, score, weight = _spike_weights(
        fc, value, variance, detect, spike_half_window, spike_k, spike_rel_floor
    )

    mean_p = float(np.mean(p))
    dc_value = float(np.mean(y) / (contact_constant * mean_p)) if mean_p != 0 else float("nan")
    return ComplianceSpectrum(
        freq_Hz=fc,
        value=value,
        n_bins=n_bins.astype(np.int64),
        variance=variance,
        coherence=coherence,
        spike=spike,
        spike_score=score,
        weight=weight,
        freq_moments_Hz=moments,
        bin_freq_Hz=fb,
        bin_value=Yb / Xb,
        bin_power=pw,
        bin_group=group.astype(np.int64),
        dc_value=dc_value,
        band_Hz=(float(f_min_Hz), float(f_max_Hz)),
        sample_rate_Hz=float(sample_rate_Hz),
        n_samples=int(n),
        contact_constant=float(contact_constant),
        exponent=float(exponent),
        mean_force_N=mean_p,
    )
