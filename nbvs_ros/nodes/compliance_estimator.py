"""compliance_estimator: complex compliance and Prony series from a soft and a hard run.

Assembles the runs it hears on ``/nbvs/force`` and ``/nbvs/deflection`` (the last
``keep_runs``), and serves ``/nbvs/estimate_compliance`` (EstimateCompliance): force
P = F_soft (Eq. 6), indentation Z_I = d_H - d_S (Eq. 7), then
:func:`nbvs_ros.core.analysis.analyze_records` (Eq. 8-12).  The spectrum and the Prony series
are latched on ``/nbvs/compliance/spectrum`` and ``/nbvs/compliance/prony``.
"""

from __future__ import annotations

import numpy as np
from nbvs_msgs.msg import ComplianceSpectrum, PronySeries
from nbvs_msgs.srv import EstimateCompliance
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node

from ..core.analysis import AnalysisInputError, AnalysisResult, analyze_records
from ..core.prony_fit import METHODS
from ..core.rig import Tip
from .blocks import LATCHED_QOS, RunCollector, StreamError, Topics, to_float_array
from .params import Param, declare
from .runner import run_node

_T = Tip()
PARAMS = (
    Param("tip_radius_m", _T.radius_m, "tip radius R (Eq. 9)", "m", 1e-10, 1e-3),
    Param("poisson_ratio", _T.poisson_ratio, "sample Poisson ratio nu (Eq. 9)", "", -0.99, 0.5),
    Param("cutoff_hz", 4500.0, "upper end of the fitted band", "Hz", 1.0, 1e7),
    Param("bins_per_decade", 20.0, "log bins of the spectrum", "", 1.0, 1000.0),
    Param("max_order", 6, "largest Prony order tried by BIC", min=1, max=12),
    Param("static_indentation", "given", "absolute indentation ('given') or solve the static "
          "offset from the DC identity", choices=("given", "self_consistent")),
    Param("keep_runs", 24, "runs kept in memory", min=2, max=1000),
)


def prony_message(series, method: str, result: AnalysisResult, session_id: str,
                  rms: float) -> PronySeries:
    msg = PronySeries(session_id=session_id, method=method, order=series.order,
                      j0_per_pa=series.J0_per_Pa, j_per_pa=list(series.J_per_Pa),
                      tau_s=list(series.tau_s),
                      instantaneous_modulus_pa=series.instantaneous_modulus_Pa,
                      relaxed_modulus_pa=series.relaxed_modulus_Pa, residual_rms_per_pa=rms)
    msg.j0_stderr_per_pa = float(series.J0_stderr or 0.0)
    msg.j_stderr_per_pa = [float(x) for x in (series.J_stderr or ())]
    msg.tau_stderr_s = [float(x) for x in (series.tau_stderr or ())]
    return msg


def spectrum_message(spec, session_id: str) -> ComplianceSpectrum:
    msg = ComplianceSpectrum(session_id=session_id)
    msg.frequency_hz = to_float_array(spec.freq_Hz)
    msg.real_per_pa = to_float_array(spec.value.real)
    msg.imag_per_pa = to_float_array(spec.value.imag)
    msg.stderr_per_pa = to_float_array(spec.stderr)
    msg.weight = to_float_array(spec.weight)
    msg.spike = [bool(s) for s in spec.spike]
    msg.bins_per_point = [int(n) for n in spec.n_bins]
    return msg


class ComplianceEstimator(Node):
    def __init__(self) -> None:
        super().__init__("compliance_estimator")
        self.p = declare(self, PARAMS)
        group = ReentrantCallbackGroup()
        self.force = RunCollector(self, Topics.FORCE, keep=self.p["keep_runs"])
        self.deflection = RunCollector(self, Topics.DEFLECTION, keep=self.p["keep_runs"])
        self.pub_spec = self.create_publisher(ComplianceSpectrum, Topics.SPECTRUM, LATCHED_QOS)
        self.pub_prony = self.create_publisher(PronySeries, Topics.PRONY, LATCHED_QOS)
        self.create_service(EstimateCompliance, Topics.ESTIMATE, self.on_estimate,
                            callback_group=group)
        self.get_logger().info("ready: /nbvs/estimate_compliance")

    def record(self, collector: RunCollector, run_id: str) -> np.ndarray:
        if collector.get(run_id) is None:
            if run_id in collector.evicted:
                raise StreamError(f"run {run_id!r} was dropped from memory (more than "
                                  f"keep_runs = {self.p['keep_runs']} runs since); raise "
                                  "keep_runs or estimate sooner")
            raise StreamError(f"run {run_id!r} was never received on {collector.topic} "
                              "(was deflection_sensor active? is the id right?)")
        return collector.wait(run_id, 10.0).record()

    def on_estimate(self, req, resp):
        method = req.method or "joint"
        try:
            if method not in METHODS:
                raise AnalysisInputError(f"unknown method {method!r}: use one of "
                                         f"{', '.join(METHODS)}")
            force = self.record(self.force, req.soft_run_id)
            d_soft = self.record(self.deflection, req.soft_run_id)
            d_hard = self.record(self.deflection, req.hard_run_id)
            if d_soft.size != d_hard.size:
                raise AnalysisInputError(
                    f"soft run has {d_soft.size} samples, hard run {d_hard.size}: replay the "
                    "same learned input on the hard reference")
            fs = self.force.get(req.soft_run_id).sample_rate_hz
            result = analyze_records(
                force, d_hard - d_soft, fs, Tip(self.p["tip_radius_m"], self.p["poisson_ratio"]),
                order=req.order or None, method=method, cutoff_Hz=self.p["cutoff_hz"],
                bins_per_decade=self.p["bins_per_decade"], max_order=self.p["max_order"],
                static=self.p["static_indentation"])
        except (StreamError, AnalysisInputError, ValueError) as exc:
            resp.success, resp.message = False, f"estimation failed: {exc}"
            self.get_logger().error(resp.message)
            return resp
        sid = req.session_id
        fit = result.fit
        resp.prony = prony_message(fit.series, fit.method, result, sid, fit.rms_residual)
        if result.paper_fit is not None:
            pf = result.paper_fit
            resp.prony_paper = prony_message(pf.series, "paper", result, sid, pf.rms_residual)
        resp.spectrum = spectrum_message(result.spectrum, sid)
        self.pub_spec.publish(resp.spectrum)
        self.pub_prony.publish(resp.prony)
        resp.success = True
        resp.message = (f"order {fit.order} ({fit.method}); E(0) = "
                        f"{result.instantaneous_modulus_Pa / 1e6:.4g} MPa, E(inf) = "
                        f"{result.relaxed_modulus_Pa / 1e6:.4g} MPa; "
                        f"{result.spectrum.n_spikes} spikes down-weighted")
        self.get_logger().info(resp.message)
        return resp


def main() -> int:
    return run_node(ComplianceEstimator)


if __name__ == "__main__":
    raise SystemExit(main())
