"""Session reports: figures of the paper (Fig. 4-11, Tables I-II) as PNGs, HTML and JSON.

``build_report(session, out_dir)`` writes ``report.html``, one PNG per figure and
``results.json``; ``build_comparison(sessions, out_dir)`` overlays several sessions;
``build_calibration_report(...)`` reports a calibration-only bag (``nbvs calibrate``).  Figure
functions live in :mod:`nbvs_ros.report.figures` (matplotlib, Agg, no pyplot).
"""

from __future__ import annotations

from .build import build_calibration_report, build_comparison, build_report, session_results

__all__ = ["build_calibration_report", "build_comparison", "build_report", "session_results"]
