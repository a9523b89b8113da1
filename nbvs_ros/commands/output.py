"""A session command's outcome: exit status, ``--json`` summary, tables and the report.

``--json`` is written for every session: ``"ok": true`` and the summary, or ``"ok": false``
with ``"error"`` and whatever is known (session id, bag, wall time) after a failure or
Ctrl-C (exit status 1 / 130; 2 when the settings do not fit the graph).  It is written
before the report is built, atomically (a temporary file renamed over it).
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..procs import check_interrupt
from .flags import flag_names
from .report import session_report

if TYPE_CHECKING:
    from ..session.options import SessionOptions


def print_iteration(r: Any) -> None:
    """One line per MIIC iteration (an nbvs_msgs/IterationReport)."""
    print(
        f"  iteration {r.iteration}: AC part E2 {r.e2_ac_percent:7.3f} %   Einf "
        f"{r.einf_ac_percent:7.3f} %   (whole signal {r.e2_percent:.2f} / "
        f"{r.einf_percent:.2f} %), guarded "
        f"{r.guarded_noise_bins + r.guarded_clipped_bins} bins",
        flush=True,
    )


def hosted_session(
    domain_id: int,
    check_alive: Callable[[], None],
    opts: SessionOptions,
    json_path: Path | None,
    t0: float,
    interrupted: str,
    holder: dict[str, Any] | None = None,
) -> dict | int:
    """Run the session (:func:`nbvs_ros.session.host.run_session`); its summary, or the exit
    status of a failure after its one ``error:`` line and JSON (2: the settings do not fit
    the graph; 1: the session failed; 130: Ctrl-C, said as ``interrupted``).

    ``t0``: ``time.monotonic()`` at the command's start (the failure's wall time);
    ``holder``: the session's node and client while it runs (a ``check_alive`` that queries
    the graph reads the node from it).
    """
    # Heavy lazy import (rclpy): `nbvs --help` does not load it.
    from ..session import SessionError, SettingsRefused
    from ..session.host import run_session

    holder = {} if holder is None else holder
    try:
        code = run_session(domain_id, check_alive, opts, holder, print_iteration)
        check_interrupt()  # a Ctrl-C whose KeyboardInterrupt a GC callback swallowed
        return code
    except SettingsRefused as exc:
        what = flag_names(str(exc))
        fail(failed(opts, holder, what, t0), json_path, what)
        return 2
    except SessionError as exc:
        fail(failed(opts, holder, str(exc), t0), json_path, f"session failed: {exc}")
        return 1
    except KeyboardInterrupt:
        fail(failed(opts, holder, "interrupted", t0), json_path, interrupted)
        return 130


def failed(opts: SessionOptions, holder: dict[str, Any], error: str, t0: float) -> dict:
    """The JSON of a failed or interrupted session: whatever is known.

    ``holder['client']`` (if the session got that far) knows the bag and whether the tip was
    withdrawn; ``t0`` is ``time.monotonic()`` at the command's start.
    """
    from ..session.results import error_fields  # heavy lazy import, as in hosted_session

    client = holder.get("client")
    out = {
        "ok": False,
        "session_id": opts.session_id,
        "error": error,
        **error_fields(error),
        "bag": getattr(client, "bag", "") or "",
        "wall_time_s": time.monotonic() - t0,
    }
    if opts.calibrate or opts.calibrate_only:
        out["withdrawn"] = bool(getattr(client, "withdrawn", False))
    return out


def fail(result: dict, json_path: Path | None, what: str) -> None:
    """``error: <what>`` (and the incomplete bag) on stderr; the failure's JSON."""
    print(f"error: {what}", file=sys.stderr, flush=True)
    if result.get("bag"):
        print(f"bag (incomplete): {result['bag']}", file=sys.stderr)
    try_write_json(result, json_path)


def write_json(result: dict, json_path: Path | None) -> None:
    """Write ``result`` to ``json_path`` (None: nowhere) atomically; OSError if it cannot."""
    if json_path is None:
        return
    json_path.parent.mkdir(parents=True, exist_ok=True)
    tmp = json_path.with_name(json_path.name + ".tmp")
    tmp.write_text(json.dumps(result, indent=2) + "\n")
    tmp.replace(json_path)


def try_write_json(result: dict, json_path: Path | None) -> bool:
    """:func:`write_json`; False after one ``error:`` line if it cannot be written."""
    try:
        write_json(result, json_path)
    except OSError as exc:
        print(f"error: cannot write the session summary {json_path}: {exc}", file=sys.stderr)
        return False
    return True


def finish(result: dict, json_path: Path | None, report: bool = True) -> int:
    """Write the JSON, print the tables, build the report; the exit status.

    The JSON comes first, so Ctrl-C afterwards loses nothing: it is one line and exit
    status 130.  A JSON path that cannot be written is one line and exit status 1.
    """
    # Heavy lazy import (rclpy through the session package): `nbvs --help` does not load it.
    from ..session.results import calibration_table, format_tables

    code = 0
    try:
        if not try_write_json(result, json_path):
            code = 1
        print(format_tables(result) if "prony" in result else "")
        print(calibration_table(result))
        print(
            f"\nsession {result['session_id']} done in {result['wall_time_s']:.1f} s"
            + (f"; bag {result['bag']}" if result.get("bag") else ""),
            flush=True,
        )
        if json_path is not None and code == 0:
            print(f"summary written to {json_path}", flush=True)
        if report and result.get("bag"):
            _report(result, json_path, write=code == 0)
        check_interrupt()  # a Ctrl-C whose KeyboardInterrupt a GC callback swallowed
        return code
    except KeyboardInterrupt:
        hint = f"; run `nbvs report {result['bag']}`" if report and result.get("bag") else ""
        print(f"error: interrupted after the session{hint}", file=sys.stderr)
        return 130


def _report(result: dict, json_path: Path | None, write: bool) -> None:
    """Build the session's report; its path goes into the JSON (rewritten when ``write``)."""
    t0 = time.monotonic()
    try:
        page = session_report(Path(result["bag"]))
    except Exception as exc:  # noqa: BLE001 - the measurement is done; say why no report
        print(f"warning: no report ({exc}); run `nbvs report {result['bag']}`", file=sys.stderr)
        return
    result["report"] = str(page)
    print(f"report: {page} ({time.monotonic() - t0:.1f} s)")
    if write:
        try_write_json(result, json_path)  # now with the report's path
