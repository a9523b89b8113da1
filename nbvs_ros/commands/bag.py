"""``nbvs bag info BAG_DIR`` and ``nbvs bag recover BAG_DIR``: inspect and repair recorded bags.

``info`` lists files, topics and message counts, the sessions, the runs of the SignalBlock topics
(blocks and samples per run and signal, gaps, missing last blocks) and the MIIC iterations; for a
half-written bag it says what is missing.  ``recover`` rebuilds an interrupted recording (see
:mod:`nbvs_ros.bag.recover`).  Errors print one ``error: ...`` line on stderr, exit status 2.
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from dataclasses import dataclass, field
from datetime import UTC, datetime

from ..bag.cdr import deserialize, signal_block_info
from ..bag.completeness import incomplete_of
from ..bag.errors import BagError, BagWarning, recover_hint
from ..bag.lock import being_recorded
from ..bag.reader import BagReader

EXIT_INPUT_ERROR = 2
SIGNAL_BLOCK = "nbvs_msgs/msg/SignalBlock"
ITERATION = "nbvs_msgs/msg/IterationReport"
SESSION_TYPES = (
    "nbvs_msgs/msg/PronySeries",
    "nbvs_msgs/msg/RigParameters",
    "nbvs_msgs/msg/ComplianceSpectrum",
)


def register(subparsers) -> argparse.ArgumentParser:
    """Add ``bag info`` and ``bag recover`` to an argparse ``subparsers`` object."""
    p = subparsers.add_parser(
        "bag", help="inspect or recover recorded bags", description=__doc__.split("\n\n")[0]
    )
    add_arguments(p)
    p.set_defaults(func=run)
    return p


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="bag_command", metavar="ACTION", required=True)
    info = sub.add_parser("info", help="topics, counts, sessions, runs and iterations of a bag")
    info.add_argument("bag_dir", metavar="BAG_DIR", help="rosbag2 bag directory")
    info.add_argument(
        "--no-runs",
        action="store_true",
        help="skip the per-run scan of SignalBlock topics (faster)",
    )
    rec = sub.add_parser("recover", help="rebuild a bag whose recorder was interrupted")
    rec.add_argument("bag_dir", metavar="BAG_DIR", help="rosbag2 bag directory")


# --------------------------------------------------------------------------- info


@dataclass
class _Signal:
    blocks: int = 0
    samples: int = 0
    next_index: int = 0
    gaps: int = 0
    last: bool = False
    rate: float = 0.0
    unit: str = ""


@dataclass
class _Run:
    run_id: str
    surface: str = ""
    record_length: int = 0
    signals: dict[str, _Signal] = field(default_factory=dict)


def _fmt_time(ns: int) -> str:
    return datetime.fromtimestamp(ns / 1e9, tz=UTC).strftime("%Y-%m-%dT%H:%M:%S.%fZ")


def _fmt_bytes(n: float) -> str:
    for unit in ("B", "kB", "MB", "GB"):
        if n < 1000 or unit == "GB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1000
    return f"{n} B"


def _scan_content(
    reader: BagReader, with_runs: bool
) -> tuple[dict[str, _Run], list, set[str], int, list[str]]:
    runs: dict[str, _Run] = {}
    iterations: list = []
    sessions: set[str] = set()
    events = 0
    notes: list[str] = []
    wanted = [
        t.name
        for t in reader.topics.values()
        if t.in_file
        and t.count
        and (
            (with_runs and t.type == SIGNAL_BLOCK)
            or t.type in (ITERATION, *SESSION_TYPES)
            or t.name == "/nbvs/session"
        )
    ]
    if not wanted:
        return runs, iterations, sessions, events, notes
    for topic, typ, _, data in reader.messages(wanted):
        try:
            if typ == SIGNAL_BLOCK:
                b = signal_block_info(data)
                run = runs.setdefault(b.run_id, _Run(b.run_id))
                run.surface = run.surface or b.surface
                run.record_length = run.record_length or b.record_length
                sig = run.signals.setdefault(
                    b.signal or topic, _Signal(rate=b.sample_rate_hz, unit=b.unit)
                )
                if b.first_sample_index != sig.next_index:
                    sig.gaps += 1
                sig.next_index = b.first_sample_index + b.n_samples
                sig.blocks += 1
                sig.samples += b.n_samples
                sig.last = sig.last or b.last
            elif typ == ITERATION:
                iterations.append(deserialize(typ, data))
            elif typ in SESSION_TYPES:
                sid = deserialize(typ, data).session_id
                if sid:
                    sessions.add(sid)
            elif topic == "/nbvs/session":
                events += 1
                try:
                    ev = json.loads(deserialize(typ, data).data)
                    if isinstance(ev, dict) and ev.get("session_id"):
                        sessions.add(str(ev["session_id"]))
                except ValueError:
                    pass
        except BagError as exc:
            note = f"{topic}: {exc}"
            if note not in notes:
                notes.append(note)
    return runs, iterations, sessions, events, notes


#: The trajectory settings ``bag info`` shows (keys of the Waveform's parameters_json).
_TRAJECTORY_KEYS = (
    ("rms_N", "rms", "N"),
    ("preload_N", "preload", "N"),
    ("duration_s", "duration", "s"),
    ("cutoff_Hz", "cutoff", "Hz"),
    ("sample_rate_Hz", "sample rate", "Hz"),
    ("f_min_Hz", "f_min", "Hz"),
    ("f0_Hz", "f_min", "Hz"),
    ("seed", "seed", ""),
)


def _trajectory_lines(reader: BagReader) -> list[str]:
    """One ``trajectory:`` line per recorded /nbvs/trajectory Waveform (its settings)."""
    t = reader.topics.get("/nbvs/trajectory")
    if t is None or not t.in_file or not t.count:
        return []
    out = []
    try:
        for _topic, _t, msg in reader.deserialized("/nbvs/trajectory"):
            try:
                p = json.loads(msg.parameters_json or "{}")
            except ValueError:
                p = {}
            parts = [
                f"{label} {p[key]:g}{' ' + unit if unit else ''}"
                for key, label, unit in _TRAJECTORY_KEYS
                if isinstance(p, dict) and isinstance(p.get(key), int | float)
            ]
            out.append(f"trajectory: {msg.waveform_id} {msg.kind}: " + ", ".join(parts))
    except BagError:
        pass  # reported with the topic's other problems
    return out


def _rig_lines(reader: BagReader) -> list[str]:
    """``rig: <backend> via <transport>, latency N samples`` of the recorded /nbvs/rig/info."""
    t = reader.topics.get("/nbvs/rig/info")
    if t is None or not t.in_file or not t.count:
        return []
    out = []
    try:
        for _topic, _t, msg in reader.deserialized("/nbvs/rig/info"):
            try:
                info = json.loads(msg.data or "{}")
            except ValueError:
                info = None
            if not isinstance(info, dict):
                out.append("rig:        (unreadable /nbvs/rig/info)")
                continue
            line = f"rig:        {info.get('backend', '?')} via {info.get('transport', '?')}"
            if isinstance(info.get("latency_samples"), int):
                line += f", latency {info['latency_samples']} samples"
            if info.get("nidaqmx_version"):
                line += f" (nidaqmx {info['nidaqmx_version']}, {info.get('ai_channel', '?')})"
            out.append(line)
    except BagError:
        pass  # reported with the topic's other problems
    return out


def _calibration_lines(reader: BagReader) -> list[str]:
    """``calibration: K_t ... +- ... N/m, C_t ... +- ... nm/V, f0 ... kHz, Q ...`` of the last
    recorded /nbvs/calibration/result (the latched result of a calibrating session)."""
    from ..bag.calibration import calibration_result
    from ..graph import Topics

    t = reader.topics.get(Topics.CAL_RESULT)
    if t is None or not t.in_file or not t.count:
        return []
    try:
        msgs = [m for _topic, _t, m in reader.deserialized(Topics.CAL_RESULT)]
    except BagError:
        return []  # reported with the topic's other problems
    if not msgs:
        return []
    problems: list[str] = []
    c = calibration_result(msgs[-1], problems)
    if c is None:
        return [f"calibration: UNUSABLE - {problems[0] if problems else 'invalid result'}"]

    def pm(x, se, scale: float, unit: str, digits: int = 5) -> str:
        if x is None:
            return "NA"
        out = f"{x * scale:.{digits}g}"
        if se is not None:
            out += f" +- {se * scale:.2g}"
        return f"{out} {unit}"

    k_t = pm(c["spring_constant_N_per_m"], c["spring_constant_N_per_m_stderr"], 1.0, "N/m")
    line = (
        f"calibration: K_t {k_t}, "
        f"C_t {pm(c['sensitivity_m_per_V'], c['sensitivity_m_per_V_stderr'], 1e9, 'nm/V')}, "
        f"f0 {pm(c['f0_Hz'], c['f0_Hz_stderr'], 1e-3, 'kHz')}, "
        f"Q {pm(c['Q'], c['Q_stderr'], 1.0, '', 4).strip()}"
    )
    if c.get("method"):
        line += f"  ({c['method']})"
    out = [line]
    out.extend(f"note: {p}" for p in problems)
    return out


def info_lines(reader: BagReader, with_runs: bool = True) -> list[str]:
    """The text of ``bag info``.

    Every chunk is read and CRC-checked (the content scan does it, or ``reader.verify()``), so
    a bag with a damaged chunk is reported DAMAGED even if its summary is intact; what the
    recorder saw missing (custom_data ``nbvs.incomplete``) is listed too.
    """
    runs, iterations, sessions, events, notes = _scan_content(reader, with_runs)
    reader.verify()
    recorded_missing = incomplete_of(reader.custom_data)  # what the recorder saw missing
    live = {fi.path.name: being_recorded(fi.path) for fi in reader.files}
    damaged = any(fi.damage for fi in reader.files)
    status = "complete" if reader.complete else "DAMAGED" if damaged else "INCOMPLETE"
    if recorded_missing:
        status += ", data missing"
    if any(v is not None for v in live.values()):
        status += ", being recorded"
    out = [f"bag:        {reader.bag_dir}  ({status})"]
    for fi in reader.files:
        state = "ok" if fi.complete else f"DAMAGED: {fi.problem}"
        pid = live[fi.path.name]
        if pid is not None:
            state = "open for writing" + (f" by PID {pid}" if pid else "")
        out.append(
            f"file:       {fi.path.name}  {_fmt_bytes(fi.size)}, {fi.chunks} chunks, {state}"
        )
    if reader.message_count:
        out.append(f"start:      {_fmt_time(reader.start_ns)}")
        out.append(f"duration:   {reader.duration_ns / 1e9:.3f} s")
    out.append(f"messages:   {reader.message_count}")
    meta = reader.metadata
    if meta is not None:
        out.append(
            f"metadata:   version {meta.get('version')}, ros_distro "
            f"{meta.get('ros_distro', '?')}, writer state {reader.state}"
        )
    custom = reader.custom_data
    for key in ("session_id", "session"):
        if custom.get(key):
            sessions.add(custom[key])
    if sessions or events:
        out.append(
            f"sessions:   {', '.join(sorted(sessions)) or '(unnamed)'}"
            + (f"  ({events} session events)" if events else "")
        )
    out.extend(_trajectory_lines(reader))
    out.extend(_rig_lines(reader))
    out.extend(_calibration_lines(reader))
    shown = {k: v for k, v in custom.items() if not k.startswith("nbvs.")}
    if shown:
        out.append("custom data:")
        out.extend(f"  {k}: {v}" for k, v in sorted(shown.items()))

    out.append(f"topics ({len(reader.topics)}):")
    width = max((len(t) for t in reader.topics), default=0)
    twidth = max((len(t.type) for t in reader.topics.values()), default=0)
    for t in sorted(reader.topics.values(), key=lambda x: x.name):
        flag = "" if t.in_file else "  (declared in metadata.yaml, no data on disk)"
        out.append(f"  {t.name:<{width}}  {t.type:<{twidth}}  {t.count:>8}{flag}")

    incomplete_runs: list[str] = []
    if runs:
        out.append(f"runs ({len(runs)}):")
        for run in runs.values():
            head = f"  {run.run_id}" + (f"  [{run.surface}]" if run.surface else "")
            if run.record_length:
                head += f"  record {run.record_length} samples"
            out.append(head)
            for name, s in sorted(run.signals.items()):
                flags = []
                if s.gaps:
                    flags.append(f"{s.gaps} GAP(S)")
                if not s.last:
                    flags.append("no last block")
                    incomplete_runs.append(f"{run.run_id}/{name}")
                dur = f", {s.samples / s.rate:.3f} s" if s.rate else ""
                out.append(
                    f"    {name:<12} {s.blocks:>5} blocks {s.samples:>10} samples "
                    f"({s.unit}{dur})" + (f"  {'; '.join(flags)}" if flags else "")
                )
    if iterations:
        out.append(f"iterations ({len(iterations)}):")
        for it in iterations:
            out.append(
                f"  {it.iteration:>3}  e2 {it.e2_percent:8.3f} %  einf "
                f"{it.einf_percent:8.3f} %  run {it.run_id}"
                + ("  converged" if it.converged else "")
            )

    missing: list[str] = list(recorded_missing)
    for fi in reader.files:
        if fi.complete or live[fi.path.name] is not None:
            continue
        if fi.summary:
            missing.append(
                f"{fi.path.name}: {fi.problem}; {fi.message_count} messages in "
                f"{fi.chunks} intact chunks are readable"
            )
        else:
            missing.append(
                f"{fi.path.name}: footer and summary ({fi.problem}); "
                f"{fi.message_count} messages in {fi.chunks} complete chunks are "
                "readable"
            )
    if meta is None:
        missing.append("metadata.yaml")
    elif reader.state == "recording":
        missing.append("final metadata.yaml (the writer never closed the bag)")
    hint = reader.accepted_counts
    if hint and not reader.complete:
        lost = {
            k: v - reader.counts.get(k, 0) for k, v in hint.items() if v > reader.counts.get(k, 0)
        }
        if lost:
            missing.append(
                "messages the writer accepted but that are not on disk: "
                + ", ".join(f"{k} {v}" for k, v in sorted(lost.items()))
            )
    if incomplete_runs and not reader.complete:
        missing.append("last block of " + ", ".join(incomplete_runs))
    for name, t in reader.topics.items():
        if not t.in_file:
            missing.append(f"data of {name} (declared only)")
    if missing:
        out.append("missing:")
        out.extend(f"  - {m}" for m in missing)
        if any(v is not None for v in live.values()):
            out.append("  (the recorder is still writing; run recover only after it has ended)")
        elif not reader.complete:
            out.append(f"  fix: {recover_hint(reader.bag_dir)}")
        elif recorded_missing:
            out.append(
                "  fix: the recorder did not receive these messages (nothing to recover); "
                "repeat the affected runs or the session"
            )
    out.extend(f"note: {n}" for n in notes)
    return out


# --------------------------------------------------------------------------- run


def run(args: argparse.Namespace) -> int:
    """Run ``bag info`` / ``bag recover``; BagError and OSError -> one ``error:`` line, 2."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", BagWarning)
            if args.bag_command == "info":
                reader = BagReader(args.bag_dir, warn=False)
                lines = info_lines(reader, with_runs=not args.no_runs)
                for w in reader.warnings:
                    print(f"warning: {w}", file=sys.stderr)
                print("\n".join(lines))
                return 0
            from ..bag.recover import recover

            report = recover(args.bag_dir)
            print("\n".join(report.lines()))
            return 0
    except BagError as exc:
        print(f"error: {exc}", file=sys.stderr)
    except OSError as exc:
        print(f"error: {exc.filename or args.bag_dir}: {exc.strerror or exc}", file=sys.stderr)
    return EXIT_INPUT_ERROR


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="nbvs bag", description=__doc__.split("\n\n")[0])
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
