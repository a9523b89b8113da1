"""Desired force trajectories for the MIIC learner (paper Sec. III-A).

The generators (:mod:`nbvs_ros.core.control.excitation`) build each trajectory as a whole,
periodic record in the rfft domain of that record, so it is *exactly* band-limited: every rfft
bin above ``cutoff_Hz`` is zero to machine precision and the record can be played cyclically
without a seam.  This is what MIIC (Eq. 1) needs: it zeros the
input above the cutoff, so any desired content above the cutoff could never be tracked.

Force semantics (all SI, newtons):

* ``rms_N`` is the rms of the *fluctuating* part (the standard deviation of the record); the
  generated record has exactly this rms to floating-point precision.
* ``preload_N`` is the mean (DC) force, added after the zero-mean fluctuating part is built.
  The tip must never lose contact, so ``preload_N >= 5 * rms_N`` is enforced and the final
  record is checked to stay strictly positive.

Defaults are the paper's: 50 kHz sample rate, 6 s record, 4.5 kHz cutoff (from
:class:`nbvs_ros.core.model.rig.Sampling`), 0.5 nN rms on a 3 nN preload.
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..model.rig import Sampling
from .excitation import (
    DEFAULT_PRELOAD_N,
    DEFAULT_RMS_N,
    MIN_PRELOAD_TO_RMS,
    MIN_SAMPLES,
    band_limited_white_noise,
    check_record_size,
    checked_levels,
    checked_positive,
    checked_seed,
    log_chirp,
    multisine,
    multisine_tones,
    record_frequencies_Hz,
    record_length,
)

_SAMPLING = Sampling()

__all__ = [
    "DEFAULT_F_MIN_HZ",
    "DEFAULT_PRELOAD_N",
    "DEFAULT_RMS_N",
    "MIN_PRELOAD_TO_RMS",
    "MIN_SAMPLES",
    "TRAJECTORY_KINDS",
    "TrajectorySettings",
    "canonical_kind",
    "check_settings",
    "resolve_settings",
    "Trajectory",
    "band_limited_white_noise",
    "log_chirp",
    "make_trajectory",
    "multisine",
    "record_frequencies_Hz",
]


# --------------------------------------------------------------------------------------------
# container and dispatcher
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Trajectory:
    """A desired force record with the parameters that made it.

    ``samples`` is the force in N (one period; play it cyclically), ``sample_rate_Hz`` in Hz,
    ``cutoff_Hz`` the band limit in Hz, ``kind`` one of :data:`TRAJECTORY_KINDS` and
    ``parameters`` every resolved generator argument (defaults included), enough to regenerate
    the record bit-for-bit with ``make_trajectory(kind, **parameters)``.
    """

    samples: NDArray[np.float64]
    sample_rate_Hz: float
    cutoff_Hz: float
    kind: str
    parameters: dict[str, Any] = field(default_factory=dict)

    @property
    def n_samples(self) -> int:
        return int(self.samples.size)

    @property
    def duration_s(self) -> float:
        return self.n_samples / self.sample_rate_Hz

    @property
    def time_s(self) -> NDArray[np.float64]:
        """Sample times (s), starting at 0."""
        return np.arange(self.n_samples) / self.sample_rate_Hz

    @property
    def preload_N(self) -> float:
        """Mean force (N)."""
        return float(self.samples.mean())

    @property
    def rms_N(self) -> float:
        """rms of the fluctuating part (N)."""
        return float(self.samples.std())


_GENERATORS: dict[str, Any] = {
    "white_noise": band_limited_white_noise,
    "multisine": multisine,
    "log_chirp": log_chirp,
}
_ALIASES = {
    "band_limited_white_noise": "white_noise",
    "blwn": "white_noise",
    "noise": "white_noise",
    "chirp": "log_chirp",
}
#: Keys :func:`make_trajectory` adds to ``parameters`` (ignored when passed back in).
_DERIVED_KEYS = frozenset({"n_tones_actual"})
#: Canonical trajectory kinds accepted by :func:`make_trajectory`.
TRAJECTORY_KINDS: tuple[str, ...] = tuple(_GENERATORS)


def canonical_kind(kind: str) -> str:
    """The canonical name of a trajectory kind or alias ('chirp' -> 'log_chirp'); unknown
    names are returned as they are (``make_trajectory`` refuses them)."""
    return _ALIASES.get(kind, kind)


def make_trajectory(
    kind: str = "white_noise", *, max_samples: int | None = None, **params: Any
) -> Trajectory:
    """Build a :class:`Trajectory` of ``kind`` ('white_noise', 'multisine', 'log_chirp').

    ``params`` are the generator's keyword arguments; a value of None means "use the default"
    (convenient for ROS service requests with optional fields).  Unknown kinds or parameter
    names raise ValueError naming the allowed ones.  With ``max_samples`` a record longer than
    that (``duration_s * sample_rate_Hz`` samples) is refused with ValueError *before*
    anything is allocated.
    """
    params = {k: v for k, v in params.items() if k not in _DERIVED_KEYS}
    canonical = canonical_kind(kind)
    if canonical not in _GENERATORS:
        raise ValueError(
            f"kind = {kind!r} is not one of {', '.join(TRAJECTORY_KINDS)}; pick one of them"
        )
    gen = _GENERATORS[canonical]
    sig = inspect.signature(gen)
    unknown = sorted(set(params) - set(sig.parameters))
    if unknown:
        raise ValueError(
            f"parameter {unknown[0]!r} is not accepted by kind {canonical!r}; allowed: "
            f"{', '.join(sig.parameters)}"
        )
    resolved = {
        name: (params[name] if params.get(name) is not None else p.default)
        for name, p in sig.parameters.items()
    }
    if max_samples is not None:
        check_record_size(resolved["duration_s"], resolved["sample_rate_Hz"], max_samples)
    if canonical == "multisine":
        samples, k = multisine_tones(**resolved)
        resolved["n_tones_actual"] = int(k.size)
    else:
        samples = gen(**resolved)
    if resolved.get("f_max_Hz", 0) is None:
        resolved["f_max_Hz"] = float(resolved["cutoff_Hz"])
    if resolved.get("f1_Hz", 0) is None:
        resolved["f1_Hz"] = float(resolved["cutoff_Hz"])
    return Trajectory(
        samples=samples,
        sample_rate_Hz=float(resolved["sample_rate_Hz"]),
        cutoff_Hz=float(resolved["cutoff_Hz"]),
        kind=canonical,
        parameters=resolved,
    )


# --------------------------------------------------------------------------------------------
# the user-facing settings: one resolution and one validation rule for CLI and node
# --------------------------------------------------------------------------------------------

#: Default lower frequency (Hz) of the multisine (``f_min_Hz``) and the chirp (``f0_Hz``).
DEFAULT_F_MIN_HZ: float = 10.0
#: Kinds that have a lower frequency (``f_min_Hz``); white noise starts at the first bin.
F_MIN_KINDS: tuple[str, ...] = ("multisine", "log_chirp")


@dataclass(frozen=True)
class TrajectorySettings:
    """The settings a user chooses for a trajectory (SI units).

    ``kind`` is canonical (:data:`TRAJECTORY_KINDS`); ``rms_N`` the rms of the fluctuating
    force (N), ``preload_N`` its mean (N), ``duration_s`` the record length (s),
    ``cutoff_Hz`` the band limit (Hz), ``sample_rate_Hz`` the rig's rate (Hz), ``f_min_Hz``
    the lower frequency of the multisine / chirp (Hz; unused by white noise), ``seed`` the
    white-noise phase seed and ``allow_low_preload`` lifts the ``preload_N >=
    MIN_PRELOAD_TO_RMS * rms_N`` rule (the record must still stay > 0).  Defaults: the
    paper's rig.
    """

    kind: str = "white_noise"
    rms_N: float = DEFAULT_RMS_N
    preload_N: float = DEFAULT_PRELOAD_N
    duration_s: float = _SAMPLING.duration_s
    cutoff_Hz: float = _SAMPLING.cutoff_Hz
    sample_rate_Hz: float = _SAMPLING.sample_rate_Hz
    f_min_Hz: float = DEFAULT_F_MIN_HZ
    seed: int = 0
    allow_low_preload: bool = False

    @property
    def n_samples(self) -> int:
        """Samples of the record: round(duration_s * sample_rate_Hz)."""
        return int(round(self.duration_s * self.sample_rate_Hz))

    def generator_params(self) -> tuple[str, dict[str, Any]]:
        """(kind, keyword arguments of :func:`make_trajectory`) for these settings."""
        params: dict[str, Any] = {
            "cutoff_Hz": self.cutoff_Hz,
            "duration_s": self.duration_s,
            "sample_rate_Hz": self.sample_rate_Hz,
            "rms_N": self.rms_N,
            "preload_N": self.preload_N,
            "allow_low_preload": self.allow_low_preload,
        }
        if self.kind == "white_noise":
            params["seed"] = self.seed
        elif self.kind == "multisine":
            params["f_min_Hz"] = self.f_min_Hz
        else:
            params["f0_Hz"] = self.f_min_Hz
        return self.kind, params


def resolve_settings(defaults: TrajectorySettings, **given: Any) -> TrajectorySettings:
    """``defaults`` with every given, not-None value replacing its field; then checked.

    This is the combination rule of a request and the server's defaults: a field the request
    leaves unset (None here; 0 or '' in a TrajectorySpec) takes the default.  ``kind`` may be
    an alias ('chirp', 'band_limited_white_noise'; :func:`canonical_kind`).  Asking for a
    ``f_min_Hz`` with white noise is refused (white noise has no lower frequency); a white
    noise default ``f_min_Hz`` inherited from ``defaults`` is simply unused.  Raises
    ValueError (one line naming the setting and the fix) when the result is invalid, see
    :func:`check_settings` (without the size limit: pass the result to it with
    ``max_samples``).
    """
    fields_ = {f for f in TrajectorySettings.__dataclass_fields__}
    unknown = sorted(set(given) - fields_)
    if unknown:
        raise ValueError(
            f"unknown trajectory setting {unknown[0]!r}; allowed: {', '.join(sorted(fields_))}"
        )
    values = {k: v for k, v in given.items() if v is not None}
    if "kind" in values:
        values["kind"] = canonical_kind(str(values["kind"]))
    merged = TrajectorySettings(**{**defaults.__dict__, **values})
    if merged.kind == "white_noise" and "f_min_Hz" in values:
        raise ValueError(
            f"f_min_Hz = {values['f_min_Hz']:g} Hz does not apply to white noise (it excites "
            "every bin up to cutoff_Hz); drop it or choose kind multisine or chirp"
        )
    check_settings(merged)
    return merged


def check_settings(s: TrajectorySettings, max_samples: int | None = None) -> None:
    """ValueError (one line: the setting, its value, the allowed range, the fix) unless ``s``
    can be generated: a known kind; ``rms_N > 0``; ``preload_N >= MIN_PRELOAD_TO_RMS *
    rms_N`` (or ``> 0`` with ``allow_low_preload``); ``cutoff_Hz < sample_rate_Hz / 2``;
    ``MIN_SAMPLES <= duration_s * sample_rate_Hz <= max_samples``; at least one bin in band
    (``cutoff_Hz >= 1 / duration_s``); for multisine / chirp ``0 < f_min_Hz < cutoff_Hz``;
    a seed in 0..2**32-1.  Nothing is generated (cheap: the CLI calls it before launching)."""
    if s.kind not in _GENERATORS:
        raise ValueError(
            f"kind = {s.kind!r} is not one of {', '.join(TRAJECTORY_KINDS)} (or the alias "
            "chirp); pick one of them"
        )
    checked_levels(s.rms_N, s.preload_N, s.allow_low_preload)
    record_length(s.duration_s, s.sample_rate_Hz, s.cutoff_Hz)
    if max_samples is not None:
        check_record_size(s.duration_s, s.sample_rate_Hz, max_samples)
    checked_seed(s.seed)
    if s.seed > 2**32 - 1:
        raise ValueError(f"seed = {s.seed} is out of range 0..{2**32 - 1}; pass a smaller seed")
    if s.kind in F_MIN_KINDS:
        f_min = checked_positive("f_min_Hz", s.f_min_Hz, "Hz")
        if not f_min < s.cutoff_Hz:
            raise ValueError(
                f"f_min_Hz = {f_min:g} Hz is out of range (0, cutoff_Hz = {s.cutoff_Hz:g}) Hz; "
                "lower f_min_Hz or raise cutoff_Hz"
            )
