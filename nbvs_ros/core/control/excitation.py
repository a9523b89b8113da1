"""The excitation generators of the desired force trajectories (paper Sec. III-A).

Every trajectory is a whole, periodic record built in the rfft domain of that record, so it is
*exactly* band-limited: every rfft bin above ``cutoff_Hz`` is zero to machine precision and the
record can be played cyclically without a seam.  This is what MIIC (Eq. 1) needs: it zeros the
input above the cutoff, so any desired content above the cutoff could never be tracked.

Force semantics (all SI, newtons):

* ``rms_N`` is the rms of the *fluctuating* part (the standard deviation of the record); the
  generated record has exactly this rms to floating-point precision.
* ``preload_N`` is the mean (DC) force, added after the zero-mean fluctuating part is built.
  The tip must never lose contact, so ``preload_N >= 5 * rms_N`` is enforced and the final
  record is checked to stay strictly positive.

:mod:`nbvs_ros.core.control.trajectory` wraps them in a :class:`Trajectory` and resolves the
settings.  Defaults are the paper's: 50 kHz sample rate, 6 s record, 4.5 kHz cutoff (from
:class:`nbvs_ros.core.model.rig.Sampling`), 0.5 nN rms on a 3 nN preload.
"""

from __future__ import annotations

import math
from typing import cast

import numpy as np
from numpy.typing import NDArray

from ..model.rig import Sampling

_SAMPLING = Sampling()

#: Default rms of the fluctuating force (N), ~0.5 nN as in the paper's rig.
DEFAULT_RMS_N: float = 0.5e-9
#: Default preload (mean force, N), ~3 nN.
DEFAULT_PRELOAD_N: float = 3e-9
#: Minimum preload-to-rms ratio: the force must never reach 0 (tip pull-off).
MIN_PRELOAD_TO_RMS: float = 5.0
#: Fewest samples a record may have.
MIN_SAMPLES: int = 64


# --------------------------------------------------------------------------------------------
# validation helpers: one clear line naming the parameter, its value, the range and the fix
# --------------------------------------------------------------------------------------------


def checked_finite(name: str, value: float, unit: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(
            f"{name} = {value!r} is not a number; pass a finite value in {unit}"
        ) from None
    if not math.isfinite(v):
        raise ValueError(f"{name} = {v} {unit} is not finite; pass a finite value in {unit}")
    return v


def checked_positive(name: str, value: float, unit: str) -> float:
    v = checked_finite(name, value, unit)
    if v <= 0:
        raise ValueError(f"{name} = {v:g} {unit} is out of range (0, inf) {unit}; pass a value > 0")
    return v


def record_length(duration_s: float, sample_rate_Hz: float, cutoff_Hz: float) -> tuple[int, float]:
    """Validate record timing; return (n_samples, cutoff_Hz)."""
    duration_s = checked_positive("duration_s", duration_s, "s")
    sample_rate_Hz = checked_positive("sample_rate_Hz", sample_rate_Hz, "Hz")
    cutoff_Hz = checked_positive("cutoff_Hz", cutoff_Hz, "Hz")
    n = int(round(duration_s * sample_rate_Hz))
    if n < MIN_SAMPLES:
        raise ValueError(
            f"duration_s * sample_rate_Hz = {duration_s:g} s * {sample_rate_Hz:g} Hz = {n} "
            f"samples is out of range [{MIN_SAMPLES}, inf); lengthen duration_s or raise "
            "sample_rate_Hz"
        )
    nyquist = sample_rate_Hz / 2.0
    if cutoff_Hz >= nyquist:
        raise ValueError(
            f"cutoff_Hz = {cutoff_Hz:g} Hz is out of range (0, {nyquist:g}) Hz (below Nyquist of "
            f"sample_rate_Hz = {sample_rate_Hz:g} Hz); lower cutoff_Hz or raise sample_rate_Hz"
        )
    df = sample_rate_Hz / n
    if cutoff_Hz < df:
        raise ValueError(
            f"cutoff_Hz = {cutoff_Hz:g} Hz is below the record's frequency resolution "
            f"1/duration = {df:g} Hz (no bin in band), allowed [{df:g}, {nyquist:g}) Hz; raise "
            "cutoff_Hz or lengthen duration_s"
        )
    return n, cutoff_Hz


def check_record_size(duration_s: float, sample_rate_Hz: float, max_samples: int) -> None:
    """ValueError unless ``duration_s * sample_rate_Hz`` is at most ``max_samples`` samples."""
    duration_s = checked_positive("duration_s", duration_s, "s")
    sample_rate_Hz = checked_positive("sample_rate_Hz", sample_rate_Hz, "Hz")
    n = duration_s * sample_rate_Hz
    if n > max_samples:
        raise ValueError(
            f"duration_s * sample_rate_Hz = {duration_s:g} s * {sample_rate_Hz:g} Hz = {n:.4g} "
            f"samples ({n * 8 / 2**20:.4g} MiB) exceeds max_samples = {max_samples}; allowed "
            f"duration_s <= {max_samples / sample_rate_Hz:g} s at this rate; shorten duration_s "
            "or lower sample_rate_Hz"
        )


def checked_levels(
    rms_N: float, preload_N: float, allow_low_preload: bool = False
) -> tuple[float, float]:
    """Validate the force levels: ``preload_N >= MIN_PRELOAD_TO_RMS * rms_N`` unless
    ``allow_low_preload`` (then only ``preload_N > 0``; the record must still stay > 0)."""
    rms_N = checked_positive("rms_N", rms_N, "N")
    if allow_low_preload:
        return rms_N, checked_positive("preload_N", preload_N, "N")
    preload_N = checked_finite("preload_N", preload_N, "N")
    need = MIN_PRELOAD_TO_RMS * rms_N
    if preload_N < need:
        raise ValueError(
            f"preload_N = {preload_N:g} N is out of range [{MIN_PRELOAD_TO_RMS:g} x rms_N = "
            f"{need:g} N, inf): the force could reach 0 and the tip pull off; raise preload_N "
            f"to >= {need:g} N or lower rms_N to <= {preload_N / MIN_PRELOAD_TO_RMS:g} N "
            "(or allow a lower preload explicitly: allow_low_preload / --force-preload)"
        )
    return rms_N, preload_N


def checked_seed(seed: int) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed = {seed!r} is out of range: need an integer >= 0; pass e.g. seed=0")
    return int(seed)


def finished_record(x: NDArray[np.float64], rms_N: float, preload_N: float, what: str) -> NDArray:
    """Scale a zero-mean record to exactly ``rms_N``, add the preload, check it stays > 0."""
    x = x - x.mean()  # removes the ~1e-17 residue of an exactly-zero DC bin
    rms = float(np.sqrt(np.mean(x * x)))
    if not rms > 0:
        raise ValueError(f"{what}: the band-limited record is identically zero; widen the band")
    force_N = x * (rms_N / rms) + preload_N
    i_min = int(np.argmin(force_N))
    if not force_N[i_min] > 0:
        raise ValueError(
            f"{what}: min(force) = {force_N[i_min]:g} N at sample {i_min} is out of range "
            f"(0, inf) N (crest factor {(preload_N - force_N[i_min]) / rms_N:.2f} x rms); raise "
            "preload_N or try another seed"
        )
    return force_N


def record_frequencies_Hz(n_samples: int, sample_rate_Hz: float) -> NDArray[np.float64]:
    """Frequencies (Hz) of the rfft bins of an ``n_samples`` record: k * sample_rate / n."""
    # numpy's stubs type rfftfreq as floating[Any]; it returns float64
    return cast(NDArray[np.float64], np.fft.rfftfreq(int(n_samples), d=1.0 / float(sample_rate_Hz)))


# --------------------------------------------------------------------------------------------
# generators
# --------------------------------------------------------------------------------------------


def band_limited_white_noise(
    cutoff_Hz: float = _SAMPLING.cutoff_Hz,
    duration_s: float = _SAMPLING.duration_s,
    sample_rate_Hz: float = _SAMPLING.sample_rate_Hz,
    rms_N: float = DEFAULT_RMS_N,
    preload_N: float = DEFAULT_PRELOAD_N,
    seed: int = 0,
    bins: str = "flat",
    allow_low_preload: bool = False,
) -> NDArray[np.float64]:
    """Ideal band-limited white-noise force record (N), periodic over the record.

    Built in the rfft domain of the ``n = round(duration_s * sample_rate_Hz)`` sample record:
    every bin in (0, cutoff_Hz] gets a random phase and either unit magnitude (``bins="flat"``,
    default: an exactly white periodogram, no near-empty bins, which keeps the per-bin
    noise-to-signal ratio of Eq. 5 uniform) or a complex Gaussian value (``bins="gaussian"``: a
    realisation of Gaussian white noise).  DC and every bin above the cutoff are exactly zero;
    the record is scaled to exactly ``rms_N`` and then the preload is added.

    Deterministic for a given ``seed`` (numpy ``default_rng``).  Raises ValueError for invalid
    timing, ``preload_N < 5 rms_N`` or a record whose minimum would not stay > 0.
    """
    n, cutoff_Hz = record_length(duration_s, sample_rate_Hz, cutoff_Hz)
    rms_N, preload_N = checked_levels(rms_N, preload_N, allow_low_preload)
    seed = checked_seed(seed)
    if bins not in ("flat", "gaussian"):
        raise ValueError(f"bins = {bins!r} is not one of 'flat', 'gaussian'; pick one of them")
    f = record_frequencies_Hz(n, sample_rate_Hz)
    band = (f > 0) & (f <= cutoff_Hz)
    m = int(band.sum())
    rng = np.random.default_rng(seed)
    spectrum = np.zeros(f.size, dtype=np.complex128)
    if bins == "flat":
        spectrum[band] = np.exp(2j * np.pi * rng.random(m))
    else:
        spectrum[band] = rng.standard_normal(m) + 1j * rng.standard_normal(m)
    x = np.fft.irfft(spectrum, n=n)
    return finished_record(x, rms_N, preload_N, "band_limited_white_noise")


def multisine(
    cutoff_Hz: float = _SAMPLING.cutoff_Hz,
    duration_s: float = _SAMPLING.duration_s,
    sample_rate_Hz: float = _SAMPLING.sample_rate_Hz,
    rms_N: float = DEFAULT_RMS_N,
    preload_N: float = DEFAULT_PRELOAD_N,
    f_min_Hz: float = 10.0,
    f_max_Hz: float | None = None,
    n_tones: int = 200,
    spacing: str = "log",
    allow_low_preload: bool = False,
) -> NDArray[np.float64]:
    """Schroeder-phased multisine force record (N), tones on record bins.

    ``n_tones`` equal-amplitude tones between ``f_min_Hz`` and ``f_max_Hz`` (default: the
    cutoff), log- or uniformly spaced and rounded to record bins k / duration (so the record is
    exactly periodic and leakage free); duplicate bins after rounding are merged, so at low
    frequency a log grid may yield fewer tones (see :func:`make_trajectory` parameters
    ``n_tones_actual``).  Schroeder phases (phi_i = -pi i (i - 1) / K on a uniform grid,
    generalised to the actual bins, see the code) keep the crest factor low.
    Same ``rms_N`` / ``preload_N`` semantics as :func:`band_limited_white_noise`.
    """
    return multisine_tones(
        cutoff_Hz,
        duration_s,
        sample_rate_Hz,
        rms_N,
        preload_N,
        f_min_Hz,
        f_max_Hz,
        n_tones,
        spacing,
        allow_low_preload,
    )[0]


def multisine_tones(
    cutoff_Hz: float,
    duration_s: float,
    sample_rate_Hz: float,
    rms_N: float,
    preload_N: float,
    f_min_Hz: float,
    f_max_Hz: float | None,
    n_tones: int,
    spacing: str,
    allow_low_preload: bool = False,
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    n, cutoff_Hz = record_length(duration_s, sample_rate_Hz, cutoff_Hz)
    rms_N, preload_N = checked_levels(rms_N, preload_N, allow_low_preload)
    df = sample_rate_Hz / n
    f_max_Hz = cutoff_Hz if f_max_Hz is None else checked_positive("f_max_Hz", f_max_Hz, "Hz")
    if f_max_Hz > cutoff_Hz:
        raise ValueError(
            f"f_max_Hz = {f_max_Hz:g} Hz is out of range (f_min_Hz, cutoff_Hz = {cutoff_Hz:g}] "
            "Hz; lower f_max_Hz or raise cutoff_Hz"
        )
    f_min_Hz = checked_positive("f_min_Hz", f_min_Hz, "Hz")
    if not f_min_Hz < f_max_Hz:
        raise ValueError(
            f"f_min_Hz = {f_min_Hz:g} Hz is out of range (0, f_max_Hz = {f_max_Hz:g}) Hz; lower "
            "f_min_Hz"
        )
    if isinstance(n_tones, bool) or not isinstance(n_tones, (int, np.integer)) or n_tones < 1:
        raise ValueError(f"n_tones = {n_tones!r} is out of range [1, inf); pass an integer >= 1")
    k_lo = max(1, math.ceil(f_min_Hz / df - 1e-9))
    k_hi = math.floor(f_max_Hz / df + 1e-9)
    if k_hi < k_lo:
        raise ValueError(
            f"f_min_Hz..f_max_Hz = {f_min_Hz:g}..{f_max_Hz:g} Hz contains no record bin (spacing "
            f"{df:g} Hz); widen the band or lengthen duration_s"
        )
    if spacing == "log":
        k = np.unique(np.round(np.geomspace(k_lo, k_hi, int(n_tones))).astype(np.int64))
    elif spacing in ("linear", "uniform"):
        k = np.unique(np.round(np.linspace(k_lo, k_hi, int(n_tones))).astype(np.int64))
    else:
        raise ValueError(f"spacing = {spacing!r} is not one of 'log', 'linear'; pick one of them")
    # Schroeder (1970) phases.  Uniform grid: the classic phi_i = -pi i (i - 1) / K in tone
    # index (group delay spread over the grid's own period).  Log grid (no common sub-period):
    # group delay of tone i = T * (cumulative power below it), i.e.
    # phi_i = phi_{i-1} - 2 pi (k_i - k_{i-1}) (i - 1) / K with k in record bins.
    n_k = k.size
    if spacing == "log":
        phase = -2.0 * np.pi * np.cumsum(np.diff(k, prepend=k[0]) * (np.arange(n_k) / n_k))
    else:
        i = np.arange(1, n_k + 1)
        phase = -np.pi * i * (i - 1) / n_k
    spectrum = np.zeros(n // 2 + 1, dtype=np.complex128)
    spectrum[k] = np.exp(1j * phase)
    x = np.fft.irfft(spectrum, n=n)
    return finished_record(x, rms_N, preload_N, "multisine"), k


def log_chirp(
    cutoff_Hz: float = _SAMPLING.cutoff_Hz,
    duration_s: float = _SAMPLING.duration_s,
    sample_rate_Hz: float = _SAMPLING.sample_rate_Hz,
    rms_N: float = DEFAULT_RMS_N,
    preload_N: float = DEFAULT_PRELOAD_N,
    f0_Hz: float = 10.0,
    f1_Hz: float | None = None,
    allow_low_preload: bool = False,
) -> NDArray[np.float64]:
    """Logarithmic chirp force record (N) sweeping ``f0_Hz`` -> ``f1_Hz`` (default the cutoff).

    x(t) = sin(2 pi f0 T / ln(f1/f0) * (exp(t ln(f1/f0) / T) - 1)), T = duration.  The sweep is
    then projected onto the record's band: DC and every rfft bin above ``cutoff_Hz`` are set to
    exactly zero (this also removes the wrap-around seam's broadband content), and the result is
    scaled to ``rms_N`` and offset by ``preload_N`` like the other generators.
    """
    n, cutoff_Hz = record_length(duration_s, sample_rate_Hz, cutoff_Hz)
    rms_N, preload_N = checked_levels(rms_N, preload_N, allow_low_preload)
    f1_Hz = cutoff_Hz if f1_Hz is None else checked_positive("f1_Hz", f1_Hz, "Hz")
    if f1_Hz > cutoff_Hz:
        raise ValueError(
            f"f1_Hz = {f1_Hz:g} Hz is out of range (f0_Hz, cutoff_Hz = {cutoff_Hz:g}] Hz; lower "
            "f1_Hz or raise cutoff_Hz"
        )
    f0_Hz = checked_positive("f0_Hz", f0_Hz, "Hz")
    if not f0_Hz < f1_Hz:
        raise ValueError(
            f"f0_Hz = {f0_Hz:g} Hz is out of range (0, f1_Hz = {f1_Hz:g}) Hz; lower f0_Hz"
        )
    t = np.arange(n) / sample_rate_Hz
    T = n / sample_rate_Hz
    k = math.log(f1_Hz / f0_Hz) / T
    x = np.sin(2.0 * np.pi * f0_Hz / k * np.expm1(k * t))
    spectrum = np.fft.rfft(x)
    f = record_frequencies_Hz(n, sample_rate_Hz)
    spectrum[(f == 0) | (f > cutoff_Hz)] = 0.0
    return finished_record(np.fft.irfft(spectrum, n=n), rms_N, preload_N, "log_chirp")
