"""The one check of an ``/nbvs/rig/acquire`` request, shared by every rig node (sim_plant,
daq_rig): a safe run id, a rate in (0, max], a sample count in [1, max]."""

from __future__ import annotations

import math

from ..ids import InvalidIdError, check_id


def acquire_request_problem(req, max_rate_Hz: float, max_samples: int) -> str | None:
    """Why an AcquireSignal request is refused (one line naming the fix), or None."""
    try:  # the id names the record and goes into log lines
        check_id(req.run_id, "run_id")
    except InvalidIdError as exc:
        return str(exc)
    rate, n = float(req.sample_rate_hz), int(req.n_samples)
    if not math.isfinite(rate) or not 0 < rate <= max_rate_Hz:
        return (
            f"sample_rate_hz = {rate:g} Hz is outside (0, {max_rate_Hz:g}] Hz "
            "(max_acquire_rate_hz); give a rate in that range"
        )
    if not 1 <= n <= max_samples:
        return (
            f"n_samples = {n} is outside [1, {max_samples}] (max_acquire_samples); "
            "give a sample count in that range"
        )
    return None
