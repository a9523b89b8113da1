"""Rebuild a recorded session from its bag: runs, iterations, calibration, the live result.

:func:`load_session` reads a bag written by the recorder node and returns a
:class:`LoadedSession`: the :class:`~nbvs_ros.session_data.SessionData` (desired force, every
iteration's drive/deflection/force records, the soft and hard runs of the learned input,
calibration, indenter), the estimator's settings and the live estimation result as recorded.
:func:`reanalyze` reruns the estimation (Eq. 6-12) on the recorded runs; with the recorded
settings (the indenter included, :func:`recorded_indenter`) it reproduces the live result
exactly (same code, same samples).  A cantilever calibration recorded with the session
(``--calibrate``) is in ``SessionData.calibration_record``; :func:`load_calibration` reads it
from any bag, a calibration-only one (``nbvs calibrate``, no MIIC runs) included.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..core.identification.uncertainty import CalibrationUncertainty
from ..core.model.indenter import Indenter
from ..core.model.rig import Calibration
from ..graph import Topics
from ..ids import InvalidIdError, check_id, check_session_id, sanitize_id
from ..session_data import CalibrationRecord, IterationData, RunData, SessionData
from ..stream import RunAssembler, StreamError
from .calibration import calibration_record
from .cdr import deserialize
from .errors import BagError
from .reader import BagReader

SIGNAL_TOPICS = (Topics.COMMAND, Topics.DEFLECTION, Topics.FORCE)


@dataclass
class LoadedSession:
    session: SessionData
    settings: dict  # compliance_estimator parameters used live
    live: dict | None  # the session summary of the 'end' event
    live_prony: object | None  # nbvs_msgs/PronySeries as published live
    options: dict = field(default_factory=dict)  # the session's options (its 'start' event)
    runs: dict[str, dict[str, RunAssembler]] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    #: calibration stderrs recorded in the nodes' parameters (0 there = unknown -> None)
    uncertainty: CalibrationUncertainty = field(default_factory=CalibrationUncertainty)


#: (node, ROS parameter, CalibrationUncertainty field) of the recorded calibration stderrs.
UNCERTAINTY_PARAMS = (
    ("deflection_sensor", "spring_constant_stderr_n_per_m", "spring_constant_stderr_N_per_m"),
    ("deflection_sensor", "sensitivity_stderr_m_per_v", "sensitivity_stderr_m_per_V"),
    ("compliance_estimator", "tip_radius_stderr_m", "size_stderr"),
    ("compliance_estimator", "poisson_ratio_stderr", "poisson_ratio_stderr"),
)


class CalibrationOnlyBagError(BagError):
    """The bag holds a cantilever calibration and no MIIC session (``nbvs calibrate``)."""


@dataclass
class LoadedCalibration:
    """A bag's cantilever calibration alone (:func:`load_calibration`)."""

    session_id: str
    record: CalibrationRecord
    bag_path: str = ""
    rig_parameters: dict = field(default_factory=dict)
    software_versions: dict = field(default_factory=dict)
    #: True for an ``nbvs calibrate`` bag (its 'start' event says so, or it has no runs)
    calibrate_only: bool = False
    warnings: list[str] = field(default_factory=list)


def recorded_uncertainty(params: dict) -> tuple[CalibrationUncertainty, list[str]]:
    """Calibration stderrs from the recorded node parameters (absent or 0 = unknown).

    Values that are not finite numbers >= 0 are ignored with a warning (a foreign bag).
    """
    values: dict[str, float | None] = {}
    warnings = []
    for node, key, name in UNCERTAINTY_PARAMS:
        v = _mapping(params.get(node)).get(key)
        if v is None:
            continue
        try:
            CalibrationUncertainty(**{name: v})
        except (TypeError, ValueError) as exc:
            warnings.append(f"recorded {node}.{key} ignored: {exc}")
            continue
        values[name] = float(v)
    return CalibrationUncertainty.from_recorded(values), warnings


def _assemble(
    reader: BagReader, bag_dir: Path, warnings: list[str] | None = None
) -> tuple[dict, dict]:
    """run_id -> {topic -> RunAssembler}, and the other topics' messages in order.

    A message of another topic that does not decode with the installed type (e.g. a
    PronySeries recorded before the type gained fields) is skipped with a warning: the runs,
    which the analysis needs, decode with their own type."""
    runs: dict[str, dict[str, RunAssembler]] = {}
    other: dict[str, list] = {}
    skipped: dict[str, int] = {}
    for topic, typ, _t, data in reader.messages():
        if topic in SIGNAL_TOPICS:
            msg = deserialize(typ, data)
        else:
            try:
                msg = deserialize(typ, data)
            except BagError:
                skipped[topic] = skipped.get(topic, 0) + 1
                continue
        if topic in SIGNAL_TOPICS:
            asm = runs.setdefault(msg.run_id, {}).setdefault(topic, RunAssembler(msg.run_id))
            if not asm.error:
                try:
                    asm.add(msg)
                except StreamError:
                    pass  # kept in asm.error, reported if the run is needed
        else:
            other.setdefault(topic, []).append(msg)
    if warnings is not None:
        warnings.extend(
            f"{n} {topic} message(s) do not decode with the installed message type (recorded "
            "with an older definition?): skipped, the runs are unaffected"
            for topic, n in sorted(skipped.items())
        )
    return runs, other


def _record(runs: dict, run_id: str, topic: str, bag_dir: Path) -> np.ndarray:
    asm = runs.get(run_id, {}).get(topic)
    if asm is None:
        raise BagError(
            bag_dir,
            f"run {run_id!r} has no {topic} blocks in the bag",
            "was the recorder started before the session?",
        )
    try:
        return asm.record()
    except StreamError as exc:
        raise BagError(
            bag_dir,
            f"run {run_id!r} on {topic} is unusable: {exc}",
            "run `nbvs bag recover` if the recorder crashed, or repeat the session",
        ) from None


def _events(other: dict) -> dict[str, dict]:
    out = {}
    for msg in other.get(Topics.SESSION, []):
        try:
            ev = json.loads(msg.data)
        except json.JSONDecodeError:
            continue
        if isinstance(ev, dict):
            out[str(ev.get("event", ""))] = ev
    return out


def load_session(bag_dir: str | Path) -> LoadedSession:
    """Read a session bag; BagError (one line, with the fix) when something needed is missing.

    The reader's warnings (damaged file, unusable metadata.yaml) are returned in
    ``LoadedSession.warnings`` for the caller to show; when the bag is refused, the first of
    them is part of the error, since the damage is usually why something is missing.
    """
    bag_dir = Path(bag_dir)
    reader = BagReader(bag_dir, warn=False)
    try:
        return _load(reader, bag_dir, list(reader.warnings))
    except BagError as exc:
        if not reader.warnings or isinstance(exc, CalibrationOnlyBagError):
            raise
        raise BagError(
            bag_dir, f"{exc.problem} (the bag is damaged: {reader.warnings[0]})", exc.fix
        ) from None


def _calibrate_only(start: dict | None, runs: dict, other: dict) -> bool:
    """An ``nbvs calibrate`` bag: its 'start' event says so, or calibration topics and
    neither runs nor a trajectory."""
    if _mapping((start or {}).get("options")).get("calibrate_only") is True:
        return True
    has_cal = any(other.get(t) for t in (Topics.CAL_RESULT, Topics.CAL_FORCE_CURVE))
    return has_cal and not runs and not other.get(Topics.TRAJECTORY)


def load_calibration(bag_dir: str | Path) -> LoadedCalibration:
    """A bag's cantilever calibration, e.g. of an ``nbvs calibrate`` bag (no MIIC runs).

    BagError (one line, with the fix) when the bag is unreadable or holds no usable
    calibration; malformed calibration contents are dropped with a warning in
    ``LoadedCalibration.warnings`` (never an exception).
    """
    bag_dir = Path(bag_dir)
    reader = BagReader(bag_dir, warn=False)
    warnings = list(reader.warnings)
    runs, other = _assemble(reader, bag_dir, warnings)
    events = _events(other)
    start, end = events.get("start"), events.get("end")
    sid = (start or end or {}).get("session_id")
    try:
        check_session_id(sid, "session id")
    except InvalidIdError as exc:
        if sid:
            warnings.append(f"its /nbvs/session events are not usable ({exc}): named by the bag")
        sid = sanitize_id(bag_dir.resolve().name)
    summary = _mapping((end or {}).get("summary")) or None
    rig = other.get(Topics.RIG, [])
    record = calibration_record(other, warnings, summary, rig)
    if record is None:
        raise BagError(
            bag_dir,
            "no usable cantilever calibration (/nbvs/calibration/* messages) in the bag"
            + (f" ({warnings[-1]})" if warnings else ""),
            "record one with `nbvs calibrate` or `nbvs demo --calibrate`",
        )
    params: dict = {}
    if rig:
        try:
            p = json.loads(rig[-1].parameters_json or "{}")
        except json.JSONDecodeError:
            p = None
        if isinstance(p, dict):
            params = p
        else:
            warnings.append("its /nbvs/rig_parameters parameters_json is not a JSON object")
    try:
        versions = json.loads(reader.custom_data.get("software_versions", "{}") or "{}")
    except json.JSONDecodeError:
        versions = {}
    return LoadedCalibration(
        session_id=str(sid),
        record=record,
        bag_path=str(bag_dir),
        rig_parameters=params,
        software_versions=_mapping(versions),
        calibrate_only=_calibrate_only(start, runs, other),
        warnings=warnings,
    )


def _load(reader: BagReader, bag_dir: Path, warnings: list[str]) -> LoadedSession:
    runs, other = _assemble(reader, bag_dir, warnings)
    events = _events(other)
    start, end = events.get("start"), events.get("end")
    if _calibrate_only(start, runs, other):
        raise CalibrationOnlyBagError(
            bag_dir,
            "it is a calibration-only bag (`nbvs calibrate`): no MIIC runs to analyse",
            "`nbvs report` shows its calibration, `nbvs bag info` lists it",
        )
    sid = (start or end or {}).get("session_id") or sanitize_id(bag_dir.resolve().name)
    summary = (end or {}).get("summary")
    if not isinstance(summary, dict):
        summary = None
    miic = _mapping((summary or {}).get("miic"))
    try:  # ids from the bag's contents name report folders and select runs: safe ones only
        check_session_id(sid, "session id")
        for key, value in (
            ("hard_run_id", (summary or {}).get("hard_run_id")),
            ("best_run_id", miic.get("best_run_id")),
        ):
            if value:
                check_id(value, key)
    except InvalidIdError as exc:
        raise BagError(
            bag_dir,
            f"its /nbvs/session events are not usable: {exc}",
            "the recorder refuses such ids, so this bag was altered or not written by it; "
            "fix the id in the bag's events or repeat the session",
        ) from None
    if summary is None:
        warnings.append(
            "no session 'end' event: the session did not finish; using the runs found in the bag"
        )

    rig = other.get(Topics.RIG, [])
    if not rig:
        raise BagError(
            bag_dir,
            "no /nbvs/rig_parameters message (calibration unknown)",
            "record with the recorder started by `nbvs demo`/`nbvs launch`",
        )
    rigmsg = rig[-1]
    try:
        params = json.loads(rigmsg.parameters_json or "{}")
    except json.JSONDecodeError as exc:
        params = exc  # reported below
    if not isinstance(params, dict):
        raise BagError(
            bag_dir,
            "its /nbvs/rig_parameters parameters_json is not a JSON object",
            "the recorder writes one; this bag was altered or not written by it",
        )
    cal = Calibration(rigmsg.spring_constant_n_per_m, rigmsg.sensitivity_m_per_v)
    settings = _mapping(params.get("compliance_estimator"))
    try:
        tip = recorded_indenter(rigmsg, settings)
    except ValueError as exc:
        raise BagError(
            bag_dir,
            f"the indenter recorded with the session is not usable: {exc}",
            "pass the indenter options to `nbvs analyze` (--indenter, --tip-radius, "
            "--half-angle-deg, --punch-radius, --poisson) or repeat the session",
        ) from None

    hard_ids = [r for r, t in runs.items() if _surface(t) == "hard" and _complete(t)]
    hard_id = (summary or {}).get("hard_run_id") or (hard_ids[-1] if hard_ids else None)
    if not hard_id or hard_id not in runs:
        raise BagError(
            bag_dir,
            "the bag has no hard-reference run, so there is no indentation",
            "the session ended before the replay on the hard reference; repeat it",
        )
    soft_id = miic.get("best_run_id") or _matching_soft(runs, hard_id)
    if not soft_id:
        raise BagError(
            bag_dir,
            "no soft run played the input that was replayed on the hard reference",
            "repeat the session",
        )

    trajs = other.get(Topics.TRAJECTORY, [])
    if not trajs:
        raise BagError(
            bag_dir,
            "no /nbvs/trajectory message (desired force unknown)",
            "record with the recorder started before the trajectory is generated",
        )
    traj = trajs[-1]
    fs = traj.sample_rate_hz

    def run_data(run_id: str) -> RunData:
        surface = _surface(runs.get(run_id, {}))
        return RunData(
            run_id,
            surface,
            fs,
            _record(runs, run_id, Topics.COMMAND, bag_dir),
            _record(runs, run_id, Topics.DEFLECTION, bag_dir),
            _record(runs, run_id, Topics.FORCE, bag_dir),
        )

    iterations = []
    for rep in other.get(Topics.ITERATION, []):
        if not rep.run_id.startswith(f"{sid}-"):
            continue
        rd = run_data(rep.run_id) if rep.run_id in runs and _complete(runs[rep.run_id]) else None
        iterations.append(
            IterationData(
                rep.iteration,
                rep.e2_percent,
                rep.einf_percent,
                rep.e2_ac_percent,
                rep.einf_ac_percent,
                rd,
            )
        )
    session = SessionData(
        session_id=sid,
        sample_rate_Hz=fs,
        cutoff_Hz=traj.cutoff_hz,
        desired_force_N=np.frombuffer(traj.samples, dtype=np.float64).copy(),
        iterations=iterations,
        soft_run=run_data(soft_id),
        hard_run=run_data(hard_id),
        calibration=cal,
        tip=tip,
        rig_parameters=params,
        software_versions=json.loads(reader.custom_data.get("software_versions", "{}") or "{}"),
        bag_path=str(bag_dir),
    )
    session.calibration_record = calibration_record(other, warnings, summary, rig)
    pr = other.get(Topics.PRONY, [])
    unc, unc_warnings = recorded_uncertainty(params)
    return LoadedSession(
        session,
        settings,
        summary,
        pr[-1] if pr else None,
        _mapping((start or {}).get("options")),
        runs,
        warnings + unc_warnings,
        unc,
    )


def recorded_indenter(rigmsg, settings: dict) -> Indenter:
    """The indenter the estimator used live; ValueError (one line) if it is not valid.

    ``settings`` are the compliance_estimator parameters recorded in the bag's
    ``parameters_json``: ``indenter`` (kind), ``half_angle_deg``, ``punch_radius_m``; the tip
    radius and the Poisson ratio come from the RigParameters message.  Bags recorded before
    the indenter was a parameter have none of these: the paraboloid (the paper's tip).
    """
    default = Indenter()
    return Indenter(
        kind=settings.get("indenter", "paraboloid"),
        radius_m=rigmsg.tip_radius_m,
        half_angle_deg=settings.get("half_angle_deg", default.half_angle_deg),
        punch_radius_m=settings.get("punch_radius_m", default.punch_radius_m),
        poisson_ratio=rigmsg.poisson_ratio,
    )


def _mapping(value: object) -> dict:
    """``value`` if it is a dict (JSON object), else an empty dict (crafted or foreign events)."""
    return value if isinstance(value, dict) else {}


def _surface(topics: dict[str, RunAssembler]) -> str:
    return next((a.surface for a in topics.values() if a.surface), "")


def _complete(topics: dict[str, RunAssembler]) -> bool:
    return all(
        topics.get(t) is not None and topics[t].complete and not topics[t].error
        for t in SIGNAL_TOPICS
    )


def _matching_soft(runs: dict, hard_id: str) -> str | None:
    """The soft run whose drive record equals the hard run's (the replayed input)."""
    try:
        u_hard = runs[hard_id][Topics.COMMAND].record()
    except (KeyError, StreamError):
        return None
    for run_id, topics in runs.items():
        if run_id == hard_id or _surface(topics) != "soft" or not _complete(topics):
            continue
        try:
            u = topics[Topics.COMMAND].record()
        except StreamError:
            continue
        if u.shape == u_hard.shape and np.array_equal(u, u_hard):
            return run_id
    return None


def reanalyze(
    loaded: LoadedSession,
    *,
    order: int | None = -1,
    method: str | None = None,
    tip: Indenter | None = None,
    uncertainty: CalibrationUncertainty | None = None,
    dc_constraint: bool = False,
):
    """Rerun the estimation on the recorded runs; defaults = the settings used live.

    ``order=-1`` means "as live" (the session's requested order; 0 there = BIC).  ``tip``
    overrides the recorded indenter (``loaded.session.tip``).
    ``uncertainty``: calibration stderrs (default: as recorded in the nodes' parameters),
    propagated with the recorded calibration as the nominal K_t, C_t.
    """
    # scipy (~1 s); loading a bag does not need it
    from ..core.identification.analysis import analyze_records, grouped_options  # noqa: PLC0415

    s, st, live = loaded.session, loaded.settings, loaded.live or {}
    if order == -1:  # the order the session asked for (0 = BIC); from 'end', else 'start'
        order = int(live.get("requested_order", loaded.options.get("order", 0))) or None
    method = method or live.get("method") or loaded.options.get("method") or "joint"
    kw = {}
    for key, name in (
        ("cutoff_hz", "cutoff_Hz"),
        ("bins_per_decade", "bins_per_decade"),
        ("max_order", "max_order"),
        ("static_indentation", "static"),
    ):
        if key in st:
            kw[name] = st[key]
    return analyze_records(
        s.soft_run.force_N,
        s.hard_run.deflection_m - s.soft_run.deflection_m,
        s.sample_rate_Hz,
        tip or s.tip,
        **grouped_options(
            order=order,
            method=method,
            calibration=s.calibration,
            uncertainty=uncertainty if uncertainty is not None else loaded.uncertainty,
            dc_constraint=dc_constraint,
            **kw,
        ),
    )
