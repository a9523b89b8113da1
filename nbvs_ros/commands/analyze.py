"""``nbvs analyze INPUT``: Prony creep compliance from a CSV record (paper Eq. 6-12, Table II).

INPUT is a CSV with ``time_s,force_N,indentation_m`` or ``time_s,deflection_soft_V,
deflection_hard_V`` (then ``--spring-constant`` and ``--sensitivity`` are required), or a
session bag directory recorded by the graph: its runs are rebuilt and the estimation rerun,
by default with the settings used live (which reproduces the live result exactly); options
given on the command line override them.  ``--indenter paraboloid|cone|flat`` chooses the
contact geometry (the paper's spherical tip by default: ``--tip-radius``; a cone:
``--half-angle-deg``; a flat punch: ``--punch-radius``).  Bad input prints one
``error: ...`` line on stderr and returns exit status 2.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

from ..core.identification.analysis import (
    AnalysisInputError,
    AnalysisResult,
    analyze_deflections,
    analyze_records,
    grouped_options,
    make_calibration,
    make_indenter,
)
from ..core.identification.uncertainty import CalibrationUncertainty
from ..core.model.indenter import INDENTERS, Indenter
from ..core.model.rig import Calibration, Sampling
from ..io.analysis_csv import export_csv, export_problem
from ..io.csv_input import read_csv_record
from . import argtypes
from .analyze_text import format_table

EXIT_INPUT_ERROR = 2
_TIP = Indenter()
_SAMPLING = Sampling()
#: How the indenter's fields are spelt on the command line (for its error messages).
_FLAGS = {
    "kind": "--indenter",
    "radius_m": "--tip-radius",
    "half_angle_deg": "--half-angle-deg",
    "punch_radius_m": "--punch-radius",
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``analyze`` (shared by ``register`` and ``main``)."""
    parser.add_argument("input", metavar="INPUT", help="CSV record or session bag directory")
    add_analysis_options(parser)
    for flag, help_ in (
        ("--spring-constant", "cantilever spring constant K_t (required for deflection CSVs)"),
        ("--sensitivity", "deflection sensitivity C_t (required for deflection CSVs)"),
    ):
        parser.add_argument(
            flag,
            type=float,
            default=None,
            metavar="N_PER_M" if flag == "--spring-constant" else "M_PER_V",
            help=help_,
        )
    add_output_options(parser)


#: The ``dest`` names of :func:`add_analysis_options` (what a bag's re-analysis depends on).
ANALYSIS_OPTIONS = (
    "order",
    "method",
    "indenter",
    "tip_radius",
    "half_angle_deg",
    "punch_radius",
    "poisson",
    "cutoff",
    "self_consistent_static",
    "spring_constant_stderr",
    "sensitivity_stderr",
    "tip_radius_stderr",
    "poisson_stderr",
    "dc_constraint",
)


def add_analysis_options(parser: argparse.ArgumentParser) -> None:
    """The options a bag's re-analysis takes (``analyze`` and ``batch``): ANALYSIS_OPTIONS."""
    parser.add_argument(
        "--order",
        type=argtypes.prony_order,
        default=None,
        help="Prony order n in 0..12, 0 = BIC (default: BIC over 1..6; bags: as live)",
    )
    parser.add_argument(
        "--method",
        choices=("joint", "paper"),
        default=None,
        help="joint real+imag fit (default) or the paper's separate fits",
    )
    parser.add_argument(
        "--indenter",
        choices=INDENTERS,
        default=None,
        help="contact geometry: paraboloid (spherical tip, Hertz h^3/2), cone (h^2) or flat "
        "punch (h) (default paraboloid; bags: as recorded)",
    )
    parser.add_argument(
        "--tip-radius",
        type=float,
        default=None,
        metavar="M",
        help=f"paraboloid tip radius R in m, 1e-9..1e-4 (default {_TIP.radius_m:g}; bags: "
        "as recorded)",
    )
    parser.add_argument(
        "--half-angle-deg",
        type=float,
        default=None,
        metavar="DEG",
        help=f"cone half-angle in degrees, in (0, 90) (default {_TIP.half_angle_deg:g}; "
        "bags: as recorded)",
    )
    parser.add_argument(
        "--punch-radius",
        type=float,
        default=None,
        metavar="M",
        help=f"flat punch radius a in m (default {_TIP.punch_radius_m:g}; bags: as recorded)",
    )
    parser.add_argument(
        "--poisson",
        type=float,
        default=None,
        metavar="NU",
        help=f"sample Poisson ratio (default {_TIP.poisson_ratio:g}; bags: as recorded)",
    )
    parser.add_argument(
        "--cutoff",
        type=float,
        default=None,
        metavar="HZ",
        help=f"upper end of the fitted band (default {_SAMPLING.cutoff_Hz:g} Hz; bags: as live)",
    )
    parser.add_argument(
        "--self-consistent-static",
        action="store_true",
        help="find the static indentation from the DC identity (contact points unknown)",
    )
    for flag, unit, what in (
        ("--spring-constant-stderr", "N/m", "K_t"),
        ("--sensitivity-stderr", "m/V", "C_t"),
        ("--tip-radius-stderr", "m", "the tip radius R"),
        ("--poisson-stderr", "", "the Poisson ratio nu"),
    ):
        parser.add_argument(
            flag,
            type=argtypes.stderr_value(unit),
            default=None,
            metavar="SIGMA",
            help=f"standard error of {what}{f' in {unit}' if unit else ''}, propagated to "
            "the moduli and every Prony parameter (default unknown; bags: as recorded)",
        )
    parser.add_argument(
        "--dc-constraint",
        action="store_true",
        help="condition the fit on J0 from the DC identity (absolute indentation only)",
    )


def add_output_options(parser: argparse.ArgumentParser) -> None:
    """``analyze``'s outputs: --json, --export-csv, --force, --report, --no-report."""
    parser.add_argument("--json", metavar="OUT", default=None, help="write the result as JSON")
    parser.add_argument(
        "--export-csv",
        metavar="DIR",
        type=Path,
        default=None,
        help="write spectrum.csv, rheology.csv, creep.csv and relaxation.csv (SI units) to DIR "
        "(created); existing ones are refused unless --force",
    )
    parser.add_argument(
        "--force",
        action="store_true",
        help="with --export-csv: overwrite the four CSV files if DIR already holds them",
    )
    parser.add_argument(
        "--report",
        metavar="DIR",
        type=Path,
        default=None,
        help="report folder (default reports/<session id> for a bag, "
        "reports/<file stem>-<hash of its path> for a CSV)",
    )
    parser.add_argument(
        "--no-report", action="store_true", help="bag input: do not write the HTML report"
    )


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``analyze`` sub-command to an argparse ``subparsers`` object."""
    p = subparsers.add_parser(
        "analyze",
        help="fit a Prony series to a force/indentation record",
        description=__doc__.split("\n\n")[0],
    )
    add_arguments(p)
    p.set_defaults(func=run)
    return p


def analyze_bag(path: Path, args: argparse.Namespace):
    """(AnalysisResult, LoadedSession) of a session bag; recorded settings unless overridden.

    ``args`` holds the ANALYSIS_OPTIONS (None / False = as recorded).  AnalysisInputError
    (one line) when the bag cannot be analysed.  ``nbvs batch`` runs this in its Dask tasks.
    """
    from ..bag import BagError
    from ..bag.session import load_session, reanalyze

    try:
        loaded = load_session(path)
    except BagError as exc:
        raise AnalysisInputError(str(exc)) from None
    tip = _indenter(args, loaded.session.tip)
    if args.cutoff is not None:
        loaded.settings["cutoff_hz"] = args.cutoff
    if args.self_consistent_static:
        loaded.settings["static_indentation"] = "self_consistent"
    order = -1 if args.order is None else (args.order or None)
    unc = _uncertainty(args, loaded.uncertainty)
    result = reanalyze(
        loaded,
        order=order,
        method=args.method,
        tip=tip,
        uncertainty=unc,
        dc_constraint=args.dc_constraint,
    )
    return result, loaded


def _uncertainty(
    args: argparse.Namespace, recorded: CalibrationUncertainty | None = None
) -> CalibrationUncertainty:
    """Calibration stderrs from the command line, else as recorded (None = unknown)."""
    rec = recorded or CalibrationUncertainty()

    def pick(flag: str, old: float | None) -> float | None:
        v = getattr(args, flag, None)
        return old if v is None else v

    return CalibrationUncertainty(
        pick("spring_constant_stderr", rec.spring_constant_stderr_N_per_m),
        pick("sensitivity_stderr", rec.sensitivity_stderr_m_per_V),
        pick("tip_radius_stderr", rec.size_stderr),
        pick("poisson_stderr", rec.poisson_ratio_stderr),
    )


def _analyze(args: argparse.Namespace) -> AnalysisResult:
    path = Path(args.input)
    if path.is_dir():
        result, loaded = analyze_bag(path, args)
        args._loaded = loaded
        return result
    rec = read_csv_record(path)
    args._record = rec
    tip = _indenter(args, _TIP)
    args._tip = tip
    kw = dict(
        order=args.order,
        method=args.method or "joint",
        cutoff_Hz=_SAMPLING.cutoff_Hz if args.cutoff is None else args.cutoff,
        static="self_consistent" if args.self_consistent_static else "given",
        uncertainty=_uncertainty(args),
        dc_constraint=args.dc_constraint,
    )
    if rec.kind == "deflections":
        missing = [
            n
            for n, v in (
                ("--spring-constant", args.spring_constant),
                ("--sensitivity", args.sensitivity),
            )
            if v is None
        ]
        if missing:
            raise AnalysisInputError(
                f"{path} holds deflections: pass {' and '.join(missing)} "
                "(e.g. --spring-constant 0.065 --sensitivity 85e-9)"
            )
        soft, hard = rec.deflection_soft_V, rec.deflection_hard_V
        assert soft is not None and hard is not None  # read_input checked the columns
        cal = make_calibration(args.spring_constant, args.sensitivity)
        try:
            return analyze_deflections(
                soft, hard, rec.sample_rate_Hz, tip=tip, **grouped_options(calibration=cal, **kw)
            )
        except AnalysisInputError as exc:  # name the file the bad data came from
            raise AnalysisInputError(f"{path}: {exc}") from None
    need = [
        (flag, nominal)
        for flag, nominal, sd in (
            ("--spring-constant", args.spring_constant, args.spring_constant_stderr),
            ("--sensitivity", args.sensitivity, args.sensitivity_stderr),
        )
        if sd is not None and nominal is None
    ]
    if need:
        raise AnalysisInputError(
            f"{' and '.join(f + '-stderr' for f, _ in need)} needs the nominal value: pass "
            f"{' and '.join(f for f, _ in need)} too (the budget propagates relative errors)"
        )
    force, indentation = rec.force_N, rec.indentation_m
    assert force is not None and indentation is not None  # read_input checked the columns
    given = (
        make_calibration(
            args.spring_constant
            if args.spring_constant is not None
            else Calibration().spring_constant_N_per_m,
            args.sensitivity if args.sensitivity is not None else Calibration().sensitivity_m_per_V,
        )
        if args.spring_constant is not None or args.sensitivity is not None
        else None
    )
    try:
        return analyze_records(
            force, indentation, rec.sample_rate_Hz, tip, **grouped_options(calibration=given, **kw)
        )
    except AnalysisInputError as exc:  # name the file the bad data came from
        raise AnalysisInputError(f"{path}: {exc}") from None


def _indenter(args: argparse.Namespace, base: Indenter) -> Indenter:
    """The indenter of the options; what is not given comes from ``base`` (default/recorded)."""
    return make_indenter(
        args.indenter,
        radius_m=args.tip_radius,
        half_angle_deg=args.half_angle_deg,
        punch_radius_m=args.punch_radius,
        poisson_ratio=args.poisson,
        base=base,
        names=_FLAGS,
    )


def run(args: argparse.Namespace) -> int:
    """Run ``analyze``; returns the exit status (0 ok, 2 bad input)."""
    from ..bag import BagError

    problem = export_problem(args.export_csv, args.force) if args.export_csv else None
    if problem is not None:  # before the analysis: it may take a while
        print(f"error: {problem}", file=sys.stderr)
        return EXIT_INPUT_ERROR
    try:
        result = _analyze(args)
        return _output(args, result)
    except (AnalysisInputError, BagError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_INPUT_ERROR


def _output(args: argparse.Namespace, result: AnalysisResult) -> int:
    """Print the tables and write the report and the JSON of ``result``; exit status."""
    print(format_table(result))
    out = result.to_dict()
    loaded = getattr(args, "_loaded", None)
    if loaded is not None:
        out.update(bag=str(Path(args.input)), session_id=loaded.session.session_id)
        for w in loaded.warnings:
            print(f"warning: {w}")
        live = loaded.live_prony
        if live is not None:
            same = (
                live.order == result.fit.order
                and live.j0_per_pa == result.series.J0_per_Pa
                and list(live.tau_s) == list(result.series.tau_s)
            )
            print(
                f"live result recorded in the bag: order {live.order}, E(0) = "
                f"{live.instantaneous_modulus_pa / 1e6:.4g} MPa, E(inf) = "
                f"{live.relaxed_modulus_pa / 1e6:.4g} MPa -> "
                + ("reproduced exactly" if same else "differs (settings changed)")
            )
            out["live_reproduced"] = bool(same)
        if not args.no_report:
            from .report import session_report

            page = _writing_report(
                args, lambda: session_report(Path(args.input), args.report, analysis=result)
            )
            if page is None:
                return EXIT_INPUT_ERROR
            out["report"] = str(page)
            print(f"report: {page}")
    elif not args.no_report:
        page = _writing_report(args, lambda: _record_report(args, result))
        if page is None:
            return EXIT_INPUT_ERROR
        out["report"] = str(page)
        print(f"report: {out['report']}")
    if args.json:
        try:
            Path(args.json).write_text(json.dumps(out, indent=2) + "\n")
        except OSError as exc:
            print(f"error: cannot write {args.json}: {exc.strerror}", file=sys.stderr)
            return EXIT_INPUT_ERROR
    if getattr(args, "export_csv", None) is not None:
        try:
            written = export_csv(result, args.export_csv)
        except OSError as exc:
            print(
                f"error: cannot write CSV files to {args.export_csv}: {exc.strerror or exc}",
                file=sys.stderr,
            )
            return EXIT_INPUT_ERROR
        print(f"csv: {', '.join(str(w) for w in written)}")
    return 0


def _writing_report(args: argparse.Namespace, build) -> Path | None:
    """``build()`` (the report page), or None after one ``error:`` line if it cannot be written."""
    if args.report is not None and args.report.exists() and not args.report.is_dir():
        print(
            f"error: --report {args.report} is a file, not a folder: pass a folder path "
            "(it is created) or --no-report",
            file=sys.stderr,
        )
        return None
    try:
        return build()
    except OSError as exc:
        where = exc.filename or args.report or "the report folder"
        print(
            f"error: cannot write the report to {where}: {exc.strerror or exc}: pass --report "
            "a folder that can be created and written (or --no-report)",
            file=sys.stderr,
        )
        return None


def record_report_name(path: Path) -> str:
    """Default report folder name of a CSV record: its stem and a hash of its resolved path.

    ``a/run.csv`` and ``b/run.csv`` get different folders (``run-<8 hex digits>``), so their
    reports never overwrite each other; the same file always gets the same folder.
    """
    digest = hashlib.sha1(str(path.resolve()).encode("utf-8", "surrogateescape")).hexdigest()
    stem = "".join(c if c.isalnum() or c in "-_." else "_" for c in path.stem) or "record"
    return f"{stem}-{digest[:8]}"


def _record_report(args: argparse.Namespace, result: AnalysisResult) -> Path:
    """Report of a CSV record: the analysis figures and tables (no runs to show)."""
    from ..ids import confined
    from ..report import build_report
    from ..session_data import from_record
    from .report import REPORTS

    rec, path = args._record, Path(args.input)
    if rec.kind == "deflections":
        cal = make_calibration(args.spring_constant, args.sensitivity)
        force = rec.deflection_soft_V * cal.spring_constant_N_per_m * cal.sensitivity_m_per_V
        h = (rec.deflection_hard_V - rec.deflection_soft_V) * cal.sensitivity_m_per_V
    else:
        cal, force, h = None, rec.force_N, rec.indentation_m
    session = from_record(path.stem, force, h, rec.sample_rate_Hz, args._tip, cal, result.cutoff_Hz)
    session.analysis = result
    return build_report(session, args.report or confined(REPORTS, record_report_name(path)))


def main(argv: list[str] | None = None) -> int:
    """Stand-alone entry point: ``python -m nbvs_ros.commands.analyze INPUT ...``."""
    parser = argparse.ArgumentParser(prog="nbvs analyze", description=__doc__.split("\n\n")[0])
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
