"""Session-level numbers of a report: which iteration to show and the z-axis response.

Thin adapters from :class:`~nbvs_ros.session_data.SessionData` to the array numerics of
:mod:`nbvs_ros.core.spectra`; both the figures and ``results.json`` take their numbers here.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..core.spectra import FrequencyResponse, frequency_response

if TYPE_CHECKING:  # pragma: no cover
    from ..session_data import IterationData, SessionData

__all__ = ["select_iteration", "session_frequency_response"]


def select_iteration(session: SessionData, iteration: int | None = None) -> IterationData | None:
    """The iteration ``iteration`` (Table I numbering), or the best-E2 one with a recorded
    run (ties: the last); None when no iteration has a run."""
    with_run = [it for it in session.iterations if it.run is not None]
    if iteration is not None:
        for it in session.iterations:
            if it.iteration == iteration:
                if it.run is None:
                    raise ValueError(f"iteration {iteration} has no recorded run")
                return it
        raise ValueError(
            f"no iteration {iteration}: the session has "
            f"{[it.iteration for it in session.iterations]}"
        )
    if not with_run:
        return None
    best = min(it.e2_percent for it in with_run)
    return [it for it in with_run if it.e2_percent == best][-1]


def session_frequency_response(session: SessionData) -> FrequencyResponse:
    """z-axis response drive (V) -> deflection (m) on the hard reference (Welch H1)."""
    r = session.hard_run
    return frequency_response(r.drive_V, r.deflection_m, r.sample_rate_Hz)
