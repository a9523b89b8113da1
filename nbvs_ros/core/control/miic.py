"""Model-less inversion-based iterative control (MIIC, paper Eq. 1-5).

MIIC learns the feedforward input u (V, piezo drive) that makes the measured output z (here the
force, N) track a desired periodic record z_d, without a plant model.  It works on the
whole-record spectra (``np.fft.rfft`` of periodic records of n samples, bins at k fs / n):

    u_0(jw) = alpha z_d(jw),                     alpha = 1 / static gain          (Eq. 1, k = 0)
    u_k(jw) = u_{k-1}(jw) z_d(jw) / z_{k-1}(jw)  for 0 < f <= cutoff             (Eq. 1, k >= 1)
    u_k(jw) = 0                                  for f > cutoff

Theorem 1 (Eq. 2-5): on a stable LTI plant G with output noise z_n, if the noise-to-signal
ratio |z_{k,n}/z_d| <= eps(w) < 1/2 (Eq. 5), the limit of u_k / u_d (u_d = z_d / G) lies in
1 - eps <= |u_k/u_d| <= (1 - eps)/(1 - 2 eps) (Eq. 3) and |angle(u_k/u_d)| <= asin(eps/(1-eps))
(Eq. 4).  On a noise-free LTI plant one unclipped step is exact; with fresh noise n_k in every
run the tracking error settles at z_k - z_d ~ n_k - n_{k-1} in band plus the untouched noise
out of band, i.e. an E2 floor of about sigma_n sqrt(2 f_in + (1 - f_in)) / rms(z_d), f_in the
fraction of bins in band (reported as ``predicted_e2_floor_percent``).

Practical guards (per in-band bin, counted in every :class:`IterationReport`):

* **hold**: where |z_{k-1}| <= ``noise_floor_factor`` x the noise floor (estimated robustly from
  the measured spectrum above the cutoff) the ratio is meaningless (NSR >~ 1/2 violates Eq. 5):
  keep u_{k-1} at that bin instead of Eq. 1's "otherwise 0" or a blow-up.  A pure hold would
  deadlock at bins that are small only because u_0 is too small there (plant roll-off above
  its bandwidth), so a noise-dominated bin may first take up to ``max_noise_probes``
  consecutive clipped ratio steps (growth <= ratio_max each, "probed"); if it still does not
  rise out of the noise (a notch / zero of the plant) it is held from then on.  Bins with
  |z_{k-1}| at round-off level (<= 1e-12 max |z|) are always held;
* **clip**: |z_d / z_{k-1}| is clipped to [``ratio_min``, ``ratio_max``] (default [0.2, 5])
  keeping its phase, so one bad measurement cannot move a bin by more than that factor;
* **DC**: with the contact point far from piezo zero the plant is affine, z = g (u - u_c), and
  the DC ratio step diverges when |u_c g / z_d| > 1; then DC takes a secant step
  u_dc <- u_dc + (z_d,dc - z_dc) / slope (slope from the last two runs, else the static gain).

Every report scores z_{k-1} with the Table I errors of :mod:`nbvs_ros.core.control.tracking` (E2,
Einf of the AC part, comparable with the paper's Table I, and of the whole signal beside);
the stop rules (target, stall, divergence) use the AC-part E2 by default
(``convergence_metric = 'e2_ac'``): the whole-signal E2 is diluted ~6x by the preload.  A
released u_k is checked against the safety limits of :mod:`nbvs_ros.core.control.limits`.  The
static gain and the contact offset that define u_0 come from the static hold
(:func:`nbvs_ros.core.control.hold.hold_fit`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .limits import check_force_limits, check_limits
from .miic_config import IterationReport, MIICConfig, MIICDivergedError
from .tracking import desired_norms, tracking_errors

__all__ = [
    "IterationReport",
    "MIICConfig",
    "MIICDivergedError",
    "MIICLearner",
    "initial_input",
]

#: rms / median of a Rayleigh-distributed |bin| (complex Gaussian noise): 1 / sqrt(ln 2).
_RAYLEIGH_RMS_PER_MEDIAN = 1.0 / math.sqrt(math.log(2.0))
#: Bins below this fraction of the largest in-band |z_d| count as "desired zero".
_ZERO_DESIRED_REL = 1e-12
#: Absolute hold threshold relative to max |z_{k-1}| (catches exact zeros without noise).
_HOLD_EPS_REL = 1e-12


# --------------------------------------------------------------------------------------------
# the initial input (Eq. 1, k = 0)
# --------------------------------------------------------------------------------------------


def initial_input(
    z_d: ArrayLike, static_gain: float, contact_offset_V: float = 0.0
) -> NDArray[np.float64]:
    """First MIIC input u_0 (V), Eq. 1 with k = 0: u_0 = alpha z_d, alpha = 1 / static_gain.

    With the contact point at ``contact_offset_V`` (plant z = g (u - u_c)) the DC is handled
    separately: u_0 = contact_offset_V + z_d / static_gain, i.e. the fluctuating part is
    alpha (z_d - mean z_d) and the DC is u_c + mean(z_d) / g.
    """
    g = float(static_gain)
    if g == 0.0 or not math.isfinite(g):
        raise ValueError(f"static_gain = {g:g} per V must be finite and non-zero")
    return np.asarray(z_d, dtype=np.float64) / g + float(contact_offset_V)


# --------------------------------------------------------------------------------------------
# the learner
# --------------------------------------------------------------------------------------------
@dataclass
class _Memory:
    U: NDArray[np.complex128] | None = None
    Z: NDArray[np.complex128] | None = None
    dc: list[tuple[float, float]] = field(default_factory=list)  # (mean u, mean z) per run
    best_u: NDArray[np.float64] | None = None
    best_metric: float = math.inf
    probes: NDArray[np.int64] | None = None  # consecutive noise-dominated steps per bin


class MIICLearner:
    """Whole-record MIIC learner (Eq. 1) with guards, error history and stop rules.

    ``z_d`` is the desired output record (e.g. force, N; one period, length n), ``config`` a
    :class:`MIICConfig`; ``static_gain`` (output per V) and ``contact_offset_V`` (V) come from a
    hold (:func:`nbvs_ros.core.control.hold.hold_fit`) and define u_0 and the DC secant.
    Typical loop::

        u = learner.initial_input()
        while True:
            z = run_plant(u)
            u_next, report = learner.update(u, z)
            if report.stop:
                break
            u = u_next
        u_best = learner.best_input
    """

    def __init__(
        self,
        z_d: ArrayLike,
        config: MIICConfig | None = None,
        static_gain: float | None = None,
        contact_offset_V: float = 0.0,
    ) -> None:
        self.config = config or MIICConfig()
        zd = np.asarray(z_d, dtype=np.float64).ravel()
        if zd.size < 4 or not np.isfinite(zd).all():
            raise ValueError(f"z_d must be a finite record of >= 4 samples, got {zd.size}")
        self.z_d = zd
        self.n_samples = zd.size
        if static_gain is not None and (static_gain == 0 or not math.isfinite(static_gain)):
            raise ValueError(f"static_gain = {static_gain:g} per V must be finite and non-zero")
        if self.config.dc_mode == "secant" and static_gain is None:
            raise ValueError("dc_mode = 'secant' needs static_gain; measure it with hold_fit()")
        self.static_gain = static_gain
        self.contact_offset_V = float(contact_offset_V)
        f = np.fft.rfftfreq(self.n_samples, d=1.0 / self.config.sample_rate_Hz)
        self._band = (f > 0) & (f <= self.config.cutoff_Hz)
        self._out = f > self.config.cutoff_Hz
        if not self._band.any():
            raise ValueError(
                f"no rfft bin in (0, cutoff_Hz = {self.config.cutoff_Hz:g}] Hz for a "
                f"{self.n_samples}-sample record; lengthen the record or raise the cutoff"
            )
        self.Z_d = np.fft.rfft(zd)
        self._norms = desired_norms(zd)
        self._zd_rms = float(np.sqrt(np.mean(zd**2)))
        self._zd_ac_rms = float(np.std(zd))
        zd_band = np.abs(self.Z_d[self._band])
        self._zero_desired = np.zeros_like(self._band)
        self._zero_desired[self._band] = zd_band <= _ZERO_DESIRED_REL * zd_band.max()
        self.history: list[IterationReport] = []
        self._mem = _Memory()

    # ---------------------------------------------------------------------------- properties
    @property
    def frequencies_Hz(self) -> NDArray[np.float64]:
        """rfft bin frequencies k fs / n of a record (Hz)."""
        # numpy's stubs type rfftfreq as floating[Any]; it returns float64
        f = np.fft.rfftfreq(self.n_samples, d=1.0 / self.config.sample_rate_Hz)
        return cast(NDArray[np.float64], f)

    @property
    def band_mask(self) -> NDArray[np.bool_]:
        """rfft bins in (0, cutoff]."""
        return self._band.copy()

    @property
    def best_input(self) -> NDArray[np.float64] | None:
        """The input (V) whose measured output scored the lowest convergence metric so far."""
        return None if self._mem.best_u is None else self._mem.best_u.copy()

    @property
    def converged(self) -> bool:
        return bool(self.history and self.history[-1].converged)

    @property
    def diverged(self) -> bool:
        return any(r.diverged for r in self.history)

    @property
    def metric_name(self) -> str:
        """The stop rules' metric in words: 'AC-part E2' or 'whole-signal E2'."""
        return "whole-signal E2" if self.config.convergence_metric == "e2" else "AC-part E2"

    def metric_of(self, report: IterationReport) -> float:
        """The convergence metric (%) of ``report``: its AC-part or whole-signal E2."""
        if self.config.convergence_metric == "e2":
            return report.e2_percent
        return report.e2_ac_percent

    def initial_input(self) -> NDArray[np.float64]:
        """u_0 (V) from the static gain and contact offset (Eq. 1, k = 0)."""
        if self.static_gain is None:
            raise ValueError("initial_input needs static_gain; measure it with hold_fit()")
        return initial_input(self.z_d, self.static_gain, self.contact_offset_V)

    def reset(self) -> None:
        """Forget the history (keep z_d, config, gain)."""
        self.history = []
        self._mem = _Memory()

    # ---------------------------------------------------------------------------- the update
    def _check_record(self, name: str, x: ArrayLike) -> NDArray[np.float64]:
        a = np.asarray(x, dtype=np.float64).ravel()
        if a.size != self.n_samples:
            raise ValueError(
                f"{name} has {a.size} samples but z_d has {self.n_samples}; pass whole records"
            )
        if not np.isfinite(a).all():
            raise ValueError(f"{name} contains non-finite samples; the run is corrupt")
        return a

    def noise_floor(self, Z: NDArray[np.complex128]) -> float:
        """Robust rms |bin| of the out-of-band spectrum ``Z`` (rfft units), 0 if no such bins.

        median(|Z|) / sqrt(ln 2): the rms of a Rayleigh (complex Gaussian) bin, insensitive to a
        minority of hysteresis harmonics above the cutoff.
        """
        out = np.abs(Z[self._out])
        return float(np.median(out) * _RAYLEIGH_RMS_PER_MEDIAN) if out.size else 0.0

    def _dc_step(self, u_dc: float, z_dc: float) -> tuple[float, str]:
        """Next mean input (V) and the rule used; mean values, not rfft DC bins."""
        cfg = self.config
        zd_dc = float(self.z_d.mean())
        g = self.static_gain
        mode = cfg.dc_mode
        if mode == "auto":
            if g is None:
                mode = "ratio"
            else:
                implied_offset_V = u_dc - z_dc / g
                big = abs(implied_offset_V) > cfg.dc_offset_threshold * max(abs(u_dc), 1e-300)
                mode = "secant" if big else "ratio"
        if mode == "ratio":
            if z_dc == 0.0:
                return u_dc, "ratio"
            r = zd_dc / z_dc
            mag = min(max(abs(r), cfg.ratio_min), cfg.ratio_max)
            return u_dc * math.copysign(mag, r), "ratio"
        slope = g
        if self._mem.dc:
            u_old, z_old = self._mem.dc[-1]
            du = u_dc - u_old
            if abs(du) > 1e-9 * max(abs(u_dc), abs(u_old), 1e-300):
                s = (z_dc - z_old) / du
                if s != 0 and math.isfinite(s) and (g is None or s * g > 0):
                    slope = s
        assert slope is not None
        return u_dc + (zd_dc - z_dc) / slope, "secant"

    def update(
        self, u_prev: ArrayLike, z_prev: ArrayLike
    ) -> tuple[NDArray[np.float64], IterationReport]:
        """One MIIC step (Eq. 1): from the input u_{k-1} (V) and its measured output z_{k-1},
        return u_k (V) and the :class:`IterationReport` of z_{k-1}.

        Raises :class:`MIICDivergedError` when the error grew two iterations in a row (if
        ``config.raise_on_divergence``) and :class:`~nbvs_ros.core.control.limits.LimitViolation` if
        ``config.limits`` is set and u_k or its predicted output violates them.
        """
        cfg = self.config
        u = self._check_record("u_prev", u_prev)
        z = self._check_record("z_prev", z_prev)
        err = tracking_errors(z, self.z_d, self._norms)
        n = self.n_samples
        U, Z = np.fft.rfft(u), np.fft.rfft(z)
        floor = self.noise_floor(Z)
        U_next, (held, probed, high, low) = self._ratio_step(U, Z, floor)
        u_dc_next, dc_rule = self._dc_step(U[0].real / n, Z[0].real / n)
        U_next[0] = u_dc_next * n
        u_next = np.fft.irfft(U_next, n=n)
        # bookkeeping: memory for the DC secant and the output prediction
        self._mem.U, self._mem.Z = U, Z
        self._mem.dc.append((U[0].real / n, Z[0].real / n))
        metric = err.e2_percent if cfg.convergence_metric == "e2" else err.e2_ac_percent
        if metric < self._mem.best_metric:
            self._mem.best_metric = metric
            self._mem.best_u = u.copy()
        k = len(self.history)
        prev = [self.metric_of(h) for h in self.history[-2:]]
        converged, diverged, reason = self._stop_rule(metric, prev, k)
        noise_rms, floor_pct, floor_ac_pct = self._predicted_floor(floor)
        report = IterationReport(
            iteration=k,
            e2_percent=err.e2_percent,
            einf_percent=err.einf_percent,
            e2_ac_percent=err.e2_ac_percent,
            einf_ac_percent=err.einf_ac_percent,
            in_band_bins=int(self._band.sum()),
            held_bins=held,
            probed_bins=probed,
            clipped_high_bins=high,
            clipped_low_bins=low,
            zero_desired_bins=int(self._zero_desired.sum()),
            dc_step=dc_rule,
            noise_rms=noise_rms,
            predicted_e2_floor_percent=floor_pct,
            converged=converged,
            diverged=diverged,
            stop_reason=reason,
            predicted_e2_ac_floor_percent=floor_ac_pct,
        )
        self.history.append(report)
        if diverged and cfg.raise_on_divergence:
            raise MIICDivergedError(
                f"MIIC diverged: {self.metric_name} grew two iterations in a row "
                f"({prev[0]:.4g} -> {prev[1]:.4g} -> {metric:.4g} %) at iteration {k}; stop, ramp "
                "down and check the static gain sign, the contact point and the noise level",
                report,
                self.history,
            )
        self._check_limits(u_next)
        return u_next, report

    def _ratio_step(
        self, U: NDArray[np.complex128], Z: NDArray[np.complex128], floor: float
    ) -> tuple[NDArray[np.complex128], tuple[int, int, int, int]]:
        """Eq. 1 on the in-band bins with the hold, probe and clip guards (DC left at 0).

        Returns U_k and the held, probed, clipped-high and clipped-low bin counts.
        """
        cfg = self.config
        band = self._band
        absZ = np.abs(Z)
        eps_abs = _HOLD_EPS_REL * float(absZ.max())  # |z| at round-off level: "zero"
        threshold = max(cfg.noise_floor_factor * floor, eps_abs)
        noisy = band & (absZ <= threshold) & ~self._zero_desired
        if self._mem.probes is None:
            self._mem.probes = np.zeros(band.size, dtype=np.int64)
        probes = self._mem.probes
        probes[~noisy] = 0
        probe = noisy & (probes < cfg.max_noise_probes) & (absZ > eps_abs)
        probes[probe] += 1
        hold = noisy & ~probe
        active = band & ~hold & ~self._zero_desired
        r = np.zeros_like(Z)
        r[active] = self.Z_d[active] / Z[active]
        mag = np.abs(r)
        high = active & (mag > cfg.ratio_max)
        low = active & (mag < cfg.ratio_min)
        clip = high | low
        r[clip] *= np.clip(mag[clip], cfg.ratio_min, cfg.ratio_max) / mag[clip]
        U_next = np.zeros_like(U)
        U_next[active] = U[active] * r[active]
        U_next[hold] = U[hold]
        counts = (int(hold.sum()), int(probe.sum()), int(high.sum()), int(low.sum()))
        return U_next, counts

    def _predicted_floor(self, floor: float) -> tuple[float, float, float]:
        """Noise rms per sample and the Theorem 1 E2 plateau (whole signal, AC part; %).

        E|X_k|^2 = n sigma^2 for white noise.  On the plateau z_k - z_d ~ n_k - n_{k-1} in band
        (variance 2 f_in sigma^2); out of band the noise stays (variance (1 - f_in) sigma^2).
        """
        n = self.n_samples
        noise_rms = floor / math.sqrt(n)
        f_in = float(self._band.sum()) / (n / 2.0)
        floor_pct = 100.0 * noise_rms * math.sqrt(1.0 + f_in) / self._zd_rms
        floor_ac_pct = (
            100.0 * noise_rms * math.sqrt(1.0 + f_in) / self._zd_ac_rms
            if self._zd_ac_rms > 0
            else math.inf
        )
        return noise_rms, floor_pct, floor_ac_pct

    def _stop_rule(self, metric: float, prev: list[float], k: int) -> tuple[bool, bool, str]:
        """(converged, diverged, stop reason) of iteration ``k`` scored ``metric``."""
        cfg = self.config
        grow = 1.0 + cfg.divergence_growth
        diverged = (
            len(prev) == 2
            and metric > cfg.divergence_floor_percent
            and metric > prev[1] * grow
            and prev[1] > prev[0] * grow
        )
        if diverged:
            return False, True, "diverged"
        if metric <= cfg.target_e2_percent:
            return True, False, "target"
        if (
            prev
            and metric <= prev[-1] * grow
            and ((prev[-1] - metric) < cfg.min_relative_improvement * prev[-1])
        ):
            return True, False, "stalled"
        if k + 1 >= cfg.max_iterations:
            return False, False, "max_iterations"
        return False, False, ""

    def _check_limits(self, u_next: NDArray[np.float64]) -> None:
        """``config.limits`` on u_k and on its predicted output (LimitViolation)."""
        cfg = self.config
        if cfg.limits is None:
            return
        lim = cfg.limits
        check_limits(u_next, lim.v_min_V, lim.v_max_V, lim.max_slew_V_per_s, cfg.sample_rate_Hz)
        check_force_limits(
            self.predict_output(u_next), lim.force_min_N, lim.force_max_N, what="predicted force"
        )

    def predict_output(self, u_next: ArrayLike) -> NDArray[np.float64]:
        """Predicted output of a candidate input from the last measured run (linear model).

        Per in-band bin z_pred = z_{k-1} u_next / u_{k-1} (the local frequency response), zero
        above the cutoff, DC along the secant/static-gain slope.  Call after :meth:`update`.
        """
        mem = self._mem
        if mem.U is None or mem.Z is None:
            raise ValueError("predict_output needs a measured run; call update() first")
        n = self.n_samples
        Un = np.fft.rfft(self._check_record("u_next", u_next))
        U, Z = mem.U, mem.Z
        P = np.zeros_like(Z)
        ok = self._band & (np.abs(U) > 0)
        P[ok] = Z[ok] * (Un[ok] / U[ok])
        u_dc, z_dc = U[0].real / n, Z[0].real / n
        slope = self.static_gain
        if len(mem.dc) >= 2:
            (u0, z0), (u1, z1) = mem.dc[-2], mem.dc[-1]
            if u1 != u0 and (z1 - z0) / (u1 - u0) != 0:
                slope = (z1 - z0) / (u1 - u0)
        if slope is None:
            slope = z_dc / u_dc if u_dc != 0 else 0.0
        P[0] = (z_dc + slope * (Un[0].real / n - u_dc)) * n
        return np.fft.irfft(P, n=n)
