"""compliance_estimator: complex compliance and Prony series from a soft and a hard run.

Assembles the runs it hears on ``/nbvs/force`` and ``/nbvs/deflection`` (the last
``keep_runs``), and serves ``/nbvs/estimate_compliance`` (EstimateCompliance): force
P = F_soft (Eq. 6), indentation Z_I = d_H - d_S (Eq. 7), then
:func:`nbvs_ros.core.identification.analysis.analyze_records` (Eq. 8-12) with the indenter of the
parameters
``indenter`` (paraboloid, cone or flat punch), ``tip_radius_m``, ``half_angle_deg``,
``punch_radius_m`` and ``poisson_ratio`` (read at every request).  The spectrum and the Prony
series are latched on ``/nbvs/compliance/spectrum`` and ``/nbvs/compliance/prony``.
The uncertainty budget takes the calibration's standard errors from
``spring_constant_stderr_n_per_m`` / ``sensitivity_stderr_m_per_v`` at the calibration
``spring_constant_n_per_m`` / ``sensitivity_m_per_v`` (the deflection sensor's, set with
it: a session that calibrates sets both nodes), and the indenter's from
``tip_radius_stderr_m`` / ``poisson_ratio_stderr`` (0 = unknown, named in the budget).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from nbvs_msgs.msg import ComplianceSpectrum, PronySeries
from nbvs_msgs.srv import EstimateCompliance
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node

from ..core.identification.analysis import AnalysisInputError, analyze_records, grouped_options
from ..core.identification.compliance import indentation_m
from ..core.identification.prony_fit import METHODS
from ..core.identification.uncertainty import CalibrationUncertainty
from ..core.model.indenter import Indenter
from ..core.model.rig import Calibration, Sampling
from ..graph import LATCHED_QOS, Topics
from ..ids import check_id
from ..msgconv import prony_message, set_prony_result, spectrum_message
from ..stream import StreamError
from ..waiting import wait_until
from .collector import RunCollector
from .defaults import EstimatorDefaults
from .guard import guarded_service
from .params import Param, calibration_params, core_kwargs, declare, field_param, indenter_params
from .runner import run_node

_T = Indenter()
_S = Sampling()
_ED = EstimatorDefaults()
PARAMS = (
    *indenter_params(_T),
    *calibration_params("the deflection sensor uses (for the uncertainty budget)"),
    Param(
        "tip_radius_stderr_m",
        _ED.tip_radius_stderr_m,
        "standard error of the tip radius for the uncertainty budget (0 = unknown)",
        "m",
        0.0,
        1e-3,
    ),
    Param(
        "poisson_ratio_stderr",
        _ED.poisson_ratio_stderr,
        "standard error of nu for the uncertainty budget (0 = unknown)",
        "",
        0.0,
        1.0,
    ),
    field_param(_S, "cutoff_Hz", "upper end of the fitted band", "Hz", 1.0, 1e7),
    Param("bins_per_decade", _ED.bins_per_decade, "log bins of the spectrum", "", 1.0, 1000.0),
    Param("max_order", _ED.max_order, "largest Prony order tried by BIC", min=1, max=12),
    Param(
        "static_indentation",
        _ED.static_indentation,
        "absolute indentation ('given') or solve the static offset from the DC identity",
        choices=("given", "self_consistent"),
    ),
    Param("keep_runs", _ED.keep_runs, "runs kept in memory", min=2, max=1000, read_only=True),
)


class ComplianceEstimator(Node):
    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__("compliance_estimator", **node_kwargs)
        self.p = declare(self, PARAMS)
        group = ReentrantCallbackGroup()
        self.force = RunCollector(self, Topics.FORCE, keep=self.p["keep_runs"])
        self.deflection = RunCollector(self, Topics.DEFLECTION, keep=self.p["keep_runs"])
        self.pub_spec = self.create_publisher(
            ComplianceSpectrum, Topics.SPECTRUM, LATCHED_QOS.profile()
        )
        self.pub_prony = self.create_publisher(PronySeries, Topics.PRONY, LATCHED_QOS.profile())
        self.create_service(
            EstimateCompliance, Topics.ESTIMATE, self.on_estimate, callback_group=group
        )
        self.get_logger().info("ready: /nbvs/estimate_compliance")

    def record(self, collector: RunCollector, run_id: str, timeout_s: float = 10.0) -> np.ndarray:
        """The record of ``run_id``: wait (bounded) for its first block, then for its end.

        A request can overtake the run's first blocks (another topic, another writer; seen
        on the first session after a launch), so an unknown run is waited for before it is
        called never received.
        """
        try:
            wait_until(
                lambda: run_id in collector.runs or run_id in collector.evicted,
                timeout_s,
                "",
                error=StreamError,
                cond=collector.cond,
                poll_s=0.2,
            )
        except StreamError:
            pass
        if collector.get(run_id) is None:
            if run_id in collector.evicted:
                raise StreamError(
                    f"run {run_id!r} was dropped from memory (more than "
                    f"keep_runs = {self.p['keep_runs']} runs since); raise "
                    "keep_runs or estimate sooner"
                )
            raise StreamError(
                f"run {run_id!r} was never received on {collector.topic} "
                "(was deflection_sensor active? is the id right?)"
            )
        return collector.wait(run_id, timeout_s).record()

    @guarded_service("estimate_compliance")
    def on_estimate(self, req, resp):
        method = req.method or "joint"
        try:
            if req.session_id:
                check_id(req.session_id, "session_id")
            check_id(req.soft_run_id, "soft_run_id")
            check_id(req.hard_run_id, "hard_run_id")
            if req.soft_run_id == req.hard_run_id:
                raise AnalysisInputError(
                    f"soft_run_id and hard_run_id are the same run {req.soft_run_id!r}: the "
                    "indentation d_H - d_S (Eq. 7) needs the soft run and the replay of its "
                    "input on the hard reference; pass the hard run's id"
                )
            if method not in METHODS:
                raise AnalysisInputError(
                    f"unknown method {method!r}: use one of {', '.join(METHODS)}"
                )
            force = self.record(self.force, req.soft_run_id)
            d_soft = self.record(self.deflection, req.soft_run_id)
            d_hard = self.record(self.deflection, req.hard_run_id)
            soft = self.force.get(req.soft_run_id)
            assert soft is not None  # self.record waited for it
            fs = soft.sample_rate_hz
            result = analyze_records(
                force,
                indentation_m(d_soft, d_hard),
                fs,
                Indenter(**core_kwargs(Indenter, PARAMS, self.p)),
                **grouped_options(
                    order=req.order or None,
                    method=method,
                    cutoff_Hz=self.p["cutoff_hz"],
                    bins_per_decade=self.p["bins_per_decade"],
                    max_order=self.p["max_order"],
                    static=self.p["static_indentation"],
                    calibration=Calibration(**core_kwargs(Calibration, PARAMS, self.p)),
                    uncertainty=CalibrationUncertainty.from_recorded(
                        {
                            "spring_constant_stderr_N_per_m": self.p[
                                "spring_constant_stderr_n_per_m"
                            ],
                            "sensitivity_stderr_m_per_V": self.p["sensitivity_stderr_m_per_v"],
                            "size_stderr": self.p["tip_radius_stderr_m"],
                            "poisson_ratio_stderr": self.p["poisson_ratio_stderr"],
                        }
                    ),
                ),
            )
        except (StreamError, AnalysisInputError, ValueError) as exc:
            resp.success, resp.message = False, f"estimation failed: {exc}"
            self.get_logger().error(resp.message)
            return resp
        sid = req.session_id
        fit = result.fit
        resp.prony = prony_message(fit.series, fit.method, sid, fit.rms_residual)
        set_prony_result(resp.prony, result)  # budget, DC J0, indenter, validity warnings
        if result.paper_fit is not None:
            pf = result.paper_fit
            resp.prony_paper = prony_message(pf.series, "paper", sid, pf.rms_residual)
        resp.spectrum = spectrum_message(result.spectrum, sid)
        self.pub_spec.publish(resp.spectrum)
        self.pub_prony.publish(resp.prony)
        resp.success = True
        resp.message = (
            f"order {fit.order} ({fit.method}); E(0) = "
            f"{result.instantaneous_modulus_Pa / 1e6:.4g} MPa, E(inf) = "
            f"{result.relaxed_modulus_Pa / 1e6:.4g} MPa; "
            f"{result.spectrum.n_spikes} spikes down-weighted"
        )
        self.get_logger().info(resp.message)
        for w in result.warnings:  # validity findings: "[code] message"
            self.get_logger().warning(str(w))
        return resp


def main() -> int:
    return run_node(ComplianceEstimator)


if __name__ == "__main__":
    raise SystemExit(main())
