"""``nbvs report BAG_DIR [BAG_DIR ...] [--out DIR]``: the measurement report of recorded sessions.

One bag: the session is rebuilt from the bag, re-analysed with the recorded settings (the live
result, exactly) and written as ``report.html`` + PNG figures + ``results.json`` (default
``reports/<session id>/``).  Several bags: a comparison report overlaying their compliance
spectra and creep curves (default ``reports/compare-<ids>/``).  A calibration-only bag
(``nbvs calibrate``) gets a report of its cantilever calibration alone.  Errors: one
``error:`` line, exit status 2.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from ..ids import confined

REPORTS = Path("reports")


def register(sub) -> None:
    p = sub.add_parser(
        "report",
        help="HTML report (figures, tables) of one or more session bags",
        description=__doc__.split("\n\n")[0],
    )
    p.add_argument("bags", nargs="+", type=Path, metavar="BAG_DIR")
    p.add_argument("--out", type=Path, default=None, help="report folder")
    p.set_defaults(func=run)


def session_report(bag: Path, out: Path | None = None, analysis=None) -> Path:
    """Build the report of one bag (``analysis``: a result to show instead of the re-run)."""
    from ..bag.session import CalibrationOnlyBagError, load_session, reanalyze
    from ..report import build_report

    try:
        loaded = load_session(bag)
    except CalibrationOnlyBagError:
        if analysis is not None:
            raise
        return calibration_report(bag, out)
    if analysis is None:  # with an analysis given, the caller has shown the warnings
        _say_warnings(loaded)
    loaded.session.analysis = analysis if analysis is not None else reanalyze(loaded)
    loaded.session.tip = loaded.session.analysis.indenter  # as analysed (options included)
    return build_report(loaded.session, out or confined(REPORTS, loaded.session.session_id))


def calibration_report(bag: Path, out: Path | None = None) -> Path:
    """The report of a calibration-only bag: its cantilever calibration section only."""
    from ..bag.session import load_calibration
    from ..report import build_calibration_report

    cal = load_calibration(bag)
    _say_warnings(cal)
    return build_calibration_report(
        cal.session_id,
        cal.record,
        out or confined(REPORTS, cal.session_id),
        bag_path=cal.bag_path,
        rig_parameters=cal.rig_parameters,
        session_versions=cal.software_versions,
    )


def _say_warnings(loaded) -> None:
    for warning in loaded.warnings:
        print(f"warning: {warning}", file=sys.stderr)


def run(args: argparse.Namespace) -> int:
    from ..bag import BagError
    from ..core.identification.analysis import AnalysisInputError
    from ..stream import StreamError

    t0 = time.monotonic()
    try:
        if len(args.bags) == 1:
            page = session_report(args.bags[0], args.out)
        else:
            from ..bag.session import load_session, reanalyze
            from ..report import build_comparison

            sessions = []
            for bag in args.bags:
                loaded = load_session(bag)
                _say_warnings(loaded)
                loaded.session.analysis = reanalyze(loaded)
                sessions.append(loaded.session)
            ids = "-".join(s.session_id for s in sessions)
            name = f"compare-{ids}"[:120]
            page = build_comparison(sessions, args.out or confined(REPORTS, name))
    except (BagError, AnalysisInputError, StreamError, ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"report: {page} ({time.monotonic() - t0:.1f} s)")
    return 0
