"""The interface between the z-piezo driver and whatever moves the piezo.

A backend plays one run at a time: ``begin_run``, then ``write`` blocks of drive volts in
order (each call may block for flow control: a DAQ's FIFO, the simulated plant's
acknowledgements), then ``finish_run``, which waits until every sample has been played.
``last_output_V`` is what the piezo sees now, so the driver can ramp it to 0 V.  A DAQ backend
implements the same five methods; the driver node does not change.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..errors import NbvsError


class BackendError(NbvsError, RuntimeError):
    """The hardware (or its stand-in) did not do what was asked; the message says what."""


class BackendCancelled(BackendError):
    """A wait was ended by :meth:`Backend.cancel` (the driver is stopping), not by a fault."""


@dataclass(frozen=True)
class RunInfo:
    """What the backend must know about a run: id, rate and where the record lies."""

    run_id: str
    sample_rate_hz: float
    n_samples: int
    record_start_index: int
    record_length: int
    surface: str


class Backend(ABC):
    """One run at a time; blocks in order; finish waits until everything was played."""

    name = "abstract"

    @abstractmethod
    def begin_run(self, info: RunInfo) -> None: ...

    @abstractmethod
    def write(
        self,
        samples_V: NDArray[np.float64],
        first_index: int,
        last: bool,
        timeout_s: float,
        final: bool = False,
    ) -> None:
        """Queue samples; block while the output is ``window`` blocks ahead of the rig.

        ``final``: the ramp that ends a stopped run - :meth:`cancel` does not abort it (only
        the timeout or a rig fault does), so a deactivation still ramps paced to 0 V."""

    @abstractmethod
    def finish_run(self, timeout_s: float, final: bool = False) -> str:
        """Wait until the rig played every sample; return the surface it reported."""

    @property
    @abstractmethod
    def last_output_V(self) -> float:
        """The last sample handed to the hardware (V).  With flow control it may still be
        up to ``window`` blocks ahead of what the piezo sees; after ``finish_run`` or a final
        ramp it is what the output settles at."""

    @abstractmethod
    def cancel(self) -> None:
        """Make a blocked ``write``/``finish_run`` raise BackendError now (driver stopping)."""

    @abstractmethod
    def emergency_ramp(self, samples_V: NDArray[np.float64]) -> None:
        """Play a ramp to 0 V *now*, without flow control, after a run failed mid-way.

        Must not block on the rig (it may be the part that failed); best effort.
        """

    @property
    def enabled(self) -> bool:
        """Whether the output may be driven (a lifecycle-managed output is active)."""
        return True

    def flush(self, timeout_s: float) -> bool:  # noqa: B027 - optional hook
        """Wait until everything written has reached the hardware; True when it has."""
        return True

    def close(self) -> None:  # noqa: B027 - optional hook, most backends hold nothing
        """Release resources (publishers, device handles)."""
