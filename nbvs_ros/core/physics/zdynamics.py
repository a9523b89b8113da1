"""Linear z-axis dynamics of the piezo scanner: a sum of 2nd-order modes, exact ZOH.

    G(s) = G_dc * sum_i g_i w_i^2 / (s^2 + 2 zeta_i w_i s + w_i^2),  w_i = 2 pi f_i,  sum g_i = 1

in m/V (piezo displacement z_p per hysteresis-output volt).  The default modes reproduce the
features of the paper's Fig. 5 and text: DC gain 10 nm/V, bandwidth (first -3 dB crossing)
1.27 kHz, resonant peaks near 1.4 kHz (+0.5 dB) and 2.9 kHz (-4.6 dB), a +0.3 dB bump near
550 Hz from the damped main mode (1115 Hz, zeta 0.6).  Between the first
-3 dB crossing and the 1.4 kHz peak the gain rises above -3 dB again, so "bandwidth" here is
always the *first* crossing.

Discretisation is exact for a zero-order-held input: for each mode
[[A, B], [0, 0]] * dt is exponentiated (scipy.linalg.expm), so the state is exact at every
substep while u is held.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import expm


@dataclass(frozen=True)
class ZMode:
    """One 2nd-order mode: relative weight g (normalised over the modes), f_n (Hz), zeta."""

    weight: float
    frequency_Hz: float
    damping_ratio: float

    def __post_init__(self) -> None:
        if not np.isfinite(self.weight):
            raise ValueError(f"mode weight must be finite, got {self.weight}")
        if not (np.isfinite(self.frequency_Hz) and self.frequency_Hz > 0):
            raise ValueError(
                f"mode frequency_Hz must be finite and > 0 Hz, got {self.frequency_Hz}"
            )
        if not (np.isfinite(self.damping_ratio) and 0 < self.damping_ratio < 10):
            raise ValueError(
                f"mode damping_ratio must lie in (0, 10) (stable, not absurdly overdamped), "
                f"got {self.damping_ratio}"
            )


DEFAULT_MODES: tuple[ZMode, ...] = (
    ZMode(0.94, 1115.0, 0.60),
    ZMode(0.03, 1400.0, 0.03),
    ZMode(0.03, 2900.0, 0.03),
)


@dataclass(frozen=True)
class ZDynamics:
    """Modal z dynamics G(s) (m/V); see the module docstring."""

    dc_gain_m_per_V: float = 10e-9
    modes: tuple[ZMode, ...] = DEFAULT_MODES

    def __post_init__(self) -> None:
        if not (np.isfinite(self.dc_gain_m_per_V) and self.dc_gain_m_per_V > 0):
            raise ValueError(
                f"dc_gain_m_per_V must be finite and > 0 m/V (10e-9 on the paper's rig), "
                f"got {self.dc_gain_m_per_V}"
            )
        if len(self.modes) == 0:
            raise ValueError("z dynamics need at least one mode, got modes=()")
        total = sum(m.weight for m in self.modes)
        if not total > 0:
            raise ValueError(
                f"z-mode weights must sum to > 0 (they are normalised to 1), got "
                f"{[m.weight for m in self.modes]}"
            )

    @property
    def normalised_weights(self) -> NDArray[np.float64]:
        g = np.array([m.weight for m in self.modes], dtype=float)
        return g / g.sum()

    def frequency_response(self, f_Hz: ArrayLike) -> NDArray[np.complex128]:
        """G(j 2 pi f) in m/V."""
        s = 2j * np.pi * np.asarray(f_Hz, dtype=float)
        out = np.zeros(s.shape, dtype=np.complex128)
        for g, m in zip(self.normalised_weights, self.modes, strict=True):
            w = 2.0 * np.pi * m.frequency_Hz
            out += g * w * w / (s * s + 2.0 * m.damping_ratio * w * s + w * w)
        return self.dc_gain_m_per_V * out

    def bandwidth_Hz(self, f_max_Hz: float = 20e3, n: int = 200_001) -> float:
        """First frequency where |G| drops below |G(0)| / sqrt(2) (Hz), refined by bisection."""
        f = np.linspace(0.0, f_max_Hz, n)
        mag = np.abs(self.frequency_response(f)) / self.dc_gain_m_per_V
        below = np.nonzero(mag < 2**-0.5)[0]
        if below.size == 0:
            raise ValueError(f"|G| stays above -3 dB up to f_max_Hz = {f_max_Hz}; raise f_max_Hz")
        lo, hi = f[below[0] - 1], f[below[0]]
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if abs(self.frequency_response(mid)) / self.dc_gain_m_per_V < 2**-0.5:
                hi = mid
            else:
                lo = mid
        return float(0.5 * (lo + hi))

    def continuous_modes(self) -> list[tuple[NDArray[np.float64], NDArray[np.float64]]]:
        """Per mode (A (2x2), B (2,)) with state [z_i, dz_i/dt], z_p = sum_i z_i (m)."""
        out = []
        for g, m in zip(self.normalised_weights, self.modes, strict=True):
            w = 2.0 * np.pi * m.frequency_Hz
            A = np.array([[0.0, 1.0], [-w * w, -2.0 * m.damping_ratio * w]])
            B = np.array([0.0, self.dc_gain_m_per_V * g * w * w])
            out.append((A, B))
        return out

    def state_space(self) -> tuple[NDArray, NDArray, NDArray, NDArray]:
        """Block-diagonal continuous (A, B, C, D) of the whole G(s), input V, output m."""
        modes = self.continuous_modes()
        n = 2 * len(modes)
        A = np.zeros((n, n))
        B = np.zeros((n, 1))
        C = np.zeros((1, n))
        for i, (Ai, Bi) in enumerate(modes):
            A[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] = Ai
            B[2 * i : 2 * i + 2, 0] = Bi
            C[0, 2 * i] = 1.0
        return A, B, C, np.zeros((1, 1))

    def discretize_zoh(self, dt_s: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Exact ZOH step of length dt_s: Ad (n_modes, 2, 2), Bd (n_modes, 2)."""
        if not (np.isfinite(dt_s) and dt_s > 0):
            raise ValueError(f"dt_s must be finite and > 0 s, got {dt_s}")
        modes = self.continuous_modes()
        Ad = np.empty((len(modes), 2, 2))
        Bd = np.empty((len(modes), 2))
        for i, (A, B) in enumerate(modes):
            M = np.zeros((3, 3))
            M[:2, :2] = A * dt_s
            M[:2, 2] = B * dt_s
            E = expm(M)
            Ad[i] = E[:2, :2]
            Bd[i] = E[:2, 2]
        return Ad, Bd
