"""Rate-independent piezo hysteresis: a Prandtl-Ishlinskii (PI) operator.

The PI output is a weighted sum of play (backlash) operators,

    y_r(t) = max(u(t) - r, min(u(t) + r, y_r(t-)))          (play operator, threshold r)
    v(t)   = sum_j w_j y_{r_j}(t)

with thresholds r_j >= 0 in volts and dimensionless weights w_j >= 0.  The asymptotic slope of
every branch (once the input has travelled 2 max(r) past a reversal) is sum w_j; the defaults
use sum w_j = 1 so the piezo's DC gain stays the z-dynamics gain (10 nm/V).  For a symmetric
loop u in [c - A, c + A] the loop is widest at its centre, with

    width = sum_j 2 w_j min(r_j, A - r_j)+ ,   span = sum_j 2 w_j (A - r_j)+ .

The defaults (r = 0, 0.5, ..., 3 V; w_0 = 0.67, six weights of 0.055) give a loop width of
6.1 % of the output span for a 20 V peak-to-peak loop (chord gain 0.94); smaller loops are
relatively wider (11.8 % at 10 V p-p), as with real PZT stacks.  The operators start in the
demagnetised state y_r = 0 (the rig's piezo rests at 0 V).

The paper (Sec. I) names hysteresis as one of the hardware effects MIIC must compensate; it
gives no model, so this one is a documented modelling choice.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._kernels import pi_block

DEFAULT_THRESHOLDS_V: tuple[float, ...] = (0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0)
DEFAULT_WEIGHTS: tuple[float, ...] = (0.67, 0.055, 0.055, 0.055, 0.055, 0.055, 0.055)


@dataclass(frozen=True)
class HysteresisParams:
    """Thresholds (V, >= 0, strictly increasing) and weights (>= 0, sum > 0) of the PI operator.

    ``HysteresisParams.none()`` is the identity (no hysteresis).
    """

    thresholds_V: tuple[float, ...] = DEFAULT_THRESHOLDS_V
    weights: tuple[float, ...] = DEFAULT_WEIGHTS

    def __post_init__(self) -> None:
        thr = np.asarray(self.thresholds_V, dtype=float)
        w = np.asarray(self.weights, dtype=float)
        if thr.ndim != 1 or thr.size == 0:
            raise ValueError(
                "hysteresis thresholds_V must be a non-empty 1-D sequence, "
                f"got {self.thresholds_V!r}"
            )
        if w.shape != thr.shape:
            raise ValueError(
                f"hysteresis needs one weight per threshold: got {w.size} weights and "
                f"{thr.size} thresholds"
            )
        if not np.all(np.isfinite(thr)) or np.any(thr < 0):
            raise ValueError(
                f"hysteresis thresholds_V must be finite and >= 0 V, got {self.thresholds_V}"
            )
        if np.any(np.diff(thr) <= 0):
            raise ValueError(
                f"hysteresis thresholds_V must be strictly increasing, got {self.thresholds_V}"
            )
        if not np.all(np.isfinite(w)) or np.any(w < 0):
            raise ValueError(f"hysteresis weights must be finite and >= 0, got {self.weights}")
        if not w.sum() > 0:
            raise ValueError(f"hysteresis weights must sum to > 0, got {self.weights}")

    @classmethod
    def none(cls) -> HysteresisParams:
        """The identity operator: one play operator with r = 0 and weight 1."""
        return cls(thresholds_V=(0.0,), weights=(1.0,))

    @property
    def asymptotic_gain(self) -> float:
        """Slope of a branch far from its reversal point: sum of the weights (V/V)."""
        return float(np.sum(self.weights))

    def loop_width_fraction(self, amplitude_V: float) -> float:
        """Centre width / output span of a symmetric periodic loop of half-amplitude A (V)."""
        if not amplitude_V > 0:
            raise ValueError(f"amplitude_V must be > 0 V, got {amplitude_V}")
        r = np.asarray(self.thresholds_V)
        w = np.asarray(self.weights)
        width = np.sum(2.0 * w * np.clip(np.minimum(r, amplitude_V - r), 0.0, None))
        span = np.sum(2.0 * w * np.clip(amplitude_V - r, 0.0, None))
        return float(width / span) if span > 0 else 0.0


class PrandtlIshlinskii:
    """Stateful PI operator: ``process(u_V)`` returns v (V) per sample, state carried on."""

    def __init__(self, params: HysteresisParams | None = None) -> None:
        self.params = params if params is not None else HysteresisParams()
        self._thr = np.ascontiguousarray(self.params.thresholds_V, dtype=float)
        self._w = np.ascontiguousarray(self.params.weights, dtype=float)
        self.state = np.zeros(self._thr.size)

    def reset(self, state: ArrayLike | None = None) -> None:
        """Demagnetise (all play outputs 0) or set the play outputs y_r (V)."""
        if state is None:
            self.state = np.zeros(self._thr.size)
        else:
            st = np.array(state, dtype=float)
            if st.shape != self._thr.shape:
                raise ValueError(
                    f"play state must have {self._thr.size} entries, got shape {st.shape}"
                )
            self.state = st

    def process(self, u_V: ArrayLike) -> NDArray[np.float64]:
        """Hysteresis output v (V) for the drive samples ``u_V`` (V)."""
        u = np.ascontiguousarray(u_V, dtype=float)
        if u.ndim != 1:
            raise ValueError(f"u_V must be 1-D, got shape {u.shape}")
        if not np.all(np.isfinite(u)):
            raise ValueError("u_V contains NaN or inf; pass finite volts")
        out = np.empty_like(u)
        pi_block(u, self._thr, self._w, self.state, out)
        return out
