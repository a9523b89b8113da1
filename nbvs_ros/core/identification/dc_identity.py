"""J0 from the DC identity mean(h^m) = C J0 mean(P), and a fit conditioned on it.

With absolute indentation (both runs referenced to their contact points) the DC bins of the
records give J0 directly: ``dc_compliance`` returns it with its noise standard error, and
``constrain_J0`` conditions a Prony fit on it (the Gaussian update of the fit's covariance).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from ..model.prony import PronySeries

if TYPE_CHECKING:  # pragma: no cover
    from .compliance import ComplianceSpectrum


@dataclass(frozen=True)
class DCCompliance:
    """J0 from the DC identity mean(h^m) = C J0 mean(P) (absolute indentation only).

    ``J0_per_Pa``: mean(h^m) / (C mean(P)) (1/Pa); ``stderr_per_Pa``: its noise stderr (1/Pa);
    ``noise_power``: the residual noise power per rfft bin used (units of F[h^m]/C squared).
    """

    J0_per_Pa: float
    stderr_per_Pa: float
    noise_power: float


def _low_noise_power(spectrum: ComplianceSpectrum, n_triples: int) -> float:
    """Residual noise power per rfft bin from the lowest ``n_triples`` bin triples.

    For three neighbouring bins with H_k = Y_k / X_k the combination
    d = x0 x1 x2 [(f2 - f1) H0 + (f0 - f2) H1 + (f1 - f0) H2] cancels any H linear in f and
    has E|d|^2 = sigma^2 |c|^2, |c|^2 = |x1 x2|^2 (f2 - f1)^2 + |x2 x0|^2 (f0 - f2)^2
    + |x0 x1|^2 (f1 - f0)^2: the estimator of ``compliance_spectrum``, needing only |X|.
    """
    f = np.asarray(spectrum.bin_freq_Hz, dtype=float)
    H = np.asarray(spectrum.bin_value, dtype=complex)
    a2 = np.asarray(spectrum.bin_power, dtype=float)
    k = int(min(max(n_triples, 1), f.size - 2))
    if k < 1:
        raise ValueError("too few bins for a noise estimate")
    f0, f1, f2 = f[:k], f[1 : k + 1], f[2 : k + 2]
    H0, H1, H2 = H[:k], H[1 : k + 1], H[2 : k + 2]
    p0, p1, p2 = a2[:k], a2[1 : k + 1], a2[2 : k + 2]
    d2 = p0 * p1 * p2 * np.abs((f2 - f1) * H0 + (f0 - f2) * H1 + (f1 - f0) * H2) ** 2
    c2 = p1 * p2 * (f2 - f1) ** 2 + p2 * p0 * (f0 - f2) ** 2 + p0 * p1 * (f1 - f0) ** 2
    return float(np.sum(d2) / max(float(np.sum(c2)), 1e-300))


def dc_compliance(spectrum: ComplianceSpectrum, n_triples: int = 32) -> DCCompliance:
    """J0 from the DC identity of a ``ComplianceSpectrum``, with its noise standard error.

    The DC estimate is Y_0 / X_0 with X_0 = n mean(P), Y_0 = n mean(h^m) / C (rfft DC bins).
    Its error is (dY_0 - J0 dX_0) / X_0, the residual E = Y - H X at DC, so
    var = sigma^2 / X_0^2 with sigma^2 the residual noise power per rfft bin.  sigma^2 is taken
    from the spectrum's local residual-noise estimate of its lowest point (noise is assumed
    locally white between DC and the band's low end): variance_0 * sum |X|^2 over that
    point's bins.  Block means are not used: in a periodic band-limited record the mean of a
    block moves with the excitation itself, not only with the noise.

    Parameters
    ----------
    spectrum : ComplianceSpectrum
        From ``compliance_spectrum`` on the absolute indentation.

    Returns
    -------
    DCCompliance
    """
    sigma2 = _low_noise_power(spectrum, n_triples)
    # dc_value = mean(y)/(C mean P) = Y_0/X_0; recover X_0 = n mean(P) from J0 and Y_0
    X0 = spectrum.n_samples * float(spectrum.mean_force_N)
    if not np.isfinite(X0):
        raise ValueError("spectrum lacks its mean force: build it with compliance_spectrum")
    return DCCompliance(float(spectrum.dc_value), float(np.sqrt(sigma2) / abs(X0)), sigma2)


def constrain_J0(
    series: PronySeries,
    covariance: NDArray[np.float64],
    J0_per_Pa: float,
    J0_stderr_per_Pa: float,
) -> tuple[PronySeries, NDArray[np.float64]]:
    """Condition a fit on an independent J0 measurement (linearised constrained least squares).

    theta' = theta + S e (J0_dc - J0_fit) / (S_00 + v),  S' = S - S e e^T S / (S_00 + v),
    e = (1, 0, ...), v = J0_stderr^2: the Gaussian update, equal to adding the DC row to the
    linearised fit.  The DC bin is not among the fitted points, so the two are independent.

    Decision (``FitOptions(dc_constraint=False)`` by default): with exact contact points
    the DC J0 is ~200x sharper than the fitted one and the constrained fit is closer to the
    truth in every parameter (rms J0 error 0.59 % -> 0.003 %, tau_4 4.9 % -> 2.5 % on 1 s
    records); but the DC identity takes the static indentation at face value, so a contact
    point off by 5 % of the mean indentation makes the constrained relaxed modulus 7 % off
    instead of 3 % (tau_4 31 % instead of 2.6 %).  The fit's J0 is the safer default; the
    constraint is for records whose contact points are known well (``tests/core/
    test_uncertainty.py``).
    """
    S = np.asarray(covariance, dtype=float)
    th = np.r_[series.J0_per_Pa, series.J_per_Pa, series.tau_s].astype(float)
    n = series.order
    k = S[:, 0] / (S[0, 0] + J0_stderr_per_Pa**2)
    th2 = th + k * (J0_per_Pa - th[0])
    S2 = S - np.outer(k, S[0, :])
    sd = np.sqrt(np.clip(np.diag(S2), 0.0, None))
    tau = th2[n + 1 :]
    if np.any(tau <= 0):
        raise ValueError("the J0 constraint moved a retardation time below 0: not applied")
    out = PronySeries(
        J0_per_Pa=float(th2[0]),
        J_per_Pa=tuple(float(x) for x in th2[1 : n + 1]),
        tau_s=tuple(float(x) for x in tau),
        J0_stderr=float(sd[0]),
        J_stderr=tuple(float(x) for x in sd[1 : n + 1]),
        tau_stderr=tuple(float(x) for x in sd[n + 1 :]),
    )
    return out, S2
