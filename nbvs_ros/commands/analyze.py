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
import json
import sys
from pathlib import Path

import numpy as np

from ..core.analysis import (
    AnalysisInputError,
    AnalysisResult,
    analyze_deflections,
    analyze_records,
    make_calibration,
    make_indenter,
)
from ..core.indenter import INDENTERS, Indenter
from ..core.rig import Sampling
from ..io.csv_input import read_csv_record
from . import argtypes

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
        help=f"paraboloid tip radius R in m (default {_TIP.radius_m:g}; bags: as recorded)",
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
        "--spring-constant",
        type=float,
        default=None,
        metavar="N_PER_M",
        help="cantilever spring constant K_t (required for deflection CSVs)",
    )
    parser.add_argument(
        "--sensitivity",
        type=float,
        default=None,
        metavar="M_PER_V",
        help="deflection sensitivity C_t (required for deflection CSVs)",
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
    parser.add_argument("--json", metavar="OUT", default=None, help="write the result as JSON")
    parser.add_argument(
        "--report",
        metavar="DIR",
        type=Path,
        default=None,
        help="report folder for bag input (default reports/<session id>)",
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


def _analyze_bag(path: Path, args: argparse.Namespace):
    """(AnalysisResult, LoadedSession) of a session bag; recorded settings unless overridden."""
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
    return reanalyze(loaded, order=order, method=args.method, tip=tip), loaded


def _analyze(args: argparse.Namespace) -> AnalysisResult:
    path = Path(args.input)
    if path.is_dir():
        result, loaded = _analyze_bag(path, args)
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
        cal = make_calibration(args.spring_constant, args.sensitivity)
        return analyze_deflections(
            rec.deflection_soft_V, rec.deflection_hard_V, rec.sample_rate_Hz, cal, tip, **kw
        )
    return analyze_records(rec.force_N, rec.indentation_m, rec.sample_rate_Hz, tip, **kw)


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


def _fmt(v: float | None) -> str:
    return "NA" if v is None or not np.isfinite(v) else f"{v:.4g}"


def format_table(result: AnalysisResult) -> str:
    """Table II-style text: parameter, value, stderr, then the paper-method columns."""
    s = result.fit.series
    j = result.joint_fit
    pf = result.paper_fit
    lines = [
        f"Prony series, order {result.fit.order} "
        f"({'given' if len(j.criterion_values) == 1 else 'chosen by BIC'}), "
        f"method {result.fit.method}"
    ]
    head = f"{'param':<14}{'value':>12}{'stderr':>12}"
    if pf is not None:
        head += f"  |{'Real Part':>12}{'Imag. Part':>12}{'Average':>12}"
    lines.append(head)
    lines.append("-" * len(head))
    rows = [
        (
            "J0 (1/Pa)",
            s.J0_per_Pa,
            s.J0_stderr,
            *((pf.real.J0_per_Pa, None, pf.average.J0_per_Pa) if pf else ()),
        )
    ]
    for i in range(s.order):
        rows.append(
            (
                f"J{i + 1} (1/Pa)",
                s.J_per_Pa[i],
                (s.J_stderr or [None] * s.order)[i],
                *((pf.real.J_per_Pa[i], pf.imag.J_per_Pa[i], pf.average.J_per_Pa[i]) if pf else ()),
            )
        )
    for i in range(s.order):
        rows.append(
            (
                f"tau{i + 1} (s)",
                s.tau_s[i],
                (s.tau_stderr or [None] * s.order)[i],
                *((pf.real.tau_s[i], pf.imag.tau_s[i], pf.average.tau_s[i]) if pf else ()),
            )
        )
    for r in rows:
        line = f"{r[0]:<14}{_fmt(r[1]):>12}{_fmt(r[2]):>12}"
        if pf is not None:
            line += f"  |{_fmt(r[3]):>12}{_fmt(r[4]):>12}{_fmt(r[5]):>12}"
        lines.append(line)
    e0, e0s = result.instantaneous_modulus_Pa, result.instantaneous_modulus_stderr_Pa
    ei, eis = result.relaxed_modulus_Pa, result.relaxed_modulus_stderr_Pa
    lines.append("")
    lines.append(
        f"instantaneous modulus 1/J(0):   {e0 / 1e6:.4g} MPa"
        + (f" +- {e0s / 1e6:.2g}" if e0s is not None else "")
    )
    lines.append(
        f"relaxed modulus 1/J(inf):       {ei / 1e6:.4g} MPa"
        + (f" +- {eis / 1e6:.2g}" if eis is not None else "")
    )
    lines.append(f"indenter: {result.indenter.describe()}")
    sp = result.spectrum
    lines.append(
        f"spectrum: {len(sp)} points, {sp.band_Hz[0]:.3g}-{sp.band_Hz[1]:.4g} Hz, "
        f"{sp.n_spikes} spikes down-weighted; weighted rms residual "
        f"{result.fit.rms_residual:.3g}"
    )
    if result.static is not None:
        lines.append(
            f"static indentation (self-consistent): {result.static_offset_m:.4g} m "
            f"in {result.static.n_iterations} iterations"
        )
    for w in result.warnings:
        lines.append(f"warning: {w}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Run ``analyze``; returns the exit status (0 ok, 2 bad input)."""
    from ..bag import BagError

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

            page = session_report(Path(args.input), args.report, analysis=result)
            out["report"] = str(page)
            print(f"report: {page}")
    elif not args.no_report:
        out["report"] = str(_record_report(args, result))
        print(f"report: {out['report']}")
    if args.json:
        try:
            Path(args.json).write_text(json.dumps(out, indent=2) + "\n")
        except OSError as exc:
            print(f"error: cannot write {args.json}: {exc.strerror}", file=sys.stderr)
            return EXIT_INPUT_ERROR
    return 0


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
    return build_report(session, args.report or confined(REPORTS, path.stem))


def main(argv: list[str] | None = None) -> int:
    """Stand-alone entry point: ``python -m nbvs_ros.commands.analyze INPUT ...``."""
    parser = argparse.ArgumentParser(prog="nbvs analyze", description=__doc__.split("\n\n")[0])
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
