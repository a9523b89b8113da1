"""bag_analysis: offline re-analysis of a recorded session bag, as a node.

Reads ``bag_path`` (:func:`nbvs_ros.bag.session.load_session`), reruns the estimation with
the recorded settings unless ``order`` / ``method`` / ``indenter`` / ``tip_radius_m`` /
``half_angle_deg`` / ``punch_radius_m`` / ``poisson_ratio`` override them
(:func:`nbvs_ros.bag.session.reanalyze`), latches the result on ``/nbvs/offline/prony`` and
``/nbvs/offline/spectrum`` and, with ``report_dir`` set, writes the report there.  Exits
when done unless ``keep_alive`` (so late subscribers get the latched result).
``nbvs analyze BAG_DIR`` is the same analysis from the command line.
"""

from __future__ import annotations

from typing import Any

from nbvs_msgs.msg import ComplianceSpectrum, PronySeries
from rclpy.node import Node

from ..bag import BagError
from ..bag.session import load_session, reanalyze
from ..core.identification.analysis import AnalysisInputError, make_indenter
from ..core.model.indenter import INDENTERS, Indenter
from ..graph import LATCHED_QOS
from ..msgconv import prony_message, set_prony_result, spectrum_message
from .defaults import BagAnalysisDefaults
from .guard import one_line
from .params import Param, ParameterError, declare
from .runner import run_node

#: All read-only: the node analyses its bag once, right after start-up.
_BA = BagAnalysisDefaults()
PARAMS = (
    Param("bag_path", _BA.bag_path, "session bag directory to re-analyse", read_only=True),
    Param(
        "order",
        _BA.order,
        "Prony order: -1 = as recorded, 0 = choose by BIC",
        min=-1,
        max=12,
        read_only=True,
    ),
    Param(
        "method",
        _BA.method,
        "'' = as recorded, or 'joint' / 'paper'",
        choices=("", "joint", "paper"),
        read_only=True,
    ),
    Param(
        "indenter",
        _BA.indenter,
        "'' = as recorded, or the contact geometry",
        choices=("", *INDENTERS),
        read_only=True,
    ),
    Param(
        "tip_radius_m",
        _BA.tip_radius_m,
        "tip radius R; 0 = as recorded",
        "m",
        0.0,
        1e-3,
        read_only=True,
    ),
    Param(
        "half_angle_deg",
        _BA.half_angle_deg,
        "cone half-angle; 0 = as recorded",
        "deg",
        0.0,
        89.9,
        read_only=True,
    ),
    Param(
        "punch_radius_m",
        _BA.punch_radius_m,
        "flat punch radius; 0 = as recorded",
        "m",
        0.0,
        1e-3,
        read_only=True,
    ),
    Param(
        "poisson_ratio",
        _BA.poisson_ratio,
        "Poisson ratio; -1 = as recorded",
        "",
        -1.0,
        0.5,
        read_only=True,
    ),
    Param("report_dir", _BA.report_dir, "write the report here ('' = no report)", read_only=True),
    Param("keep_alive", _BA.keep_alive, "stay up after publishing the result", read_only=True),
)
PRONY_TOPIC = "/nbvs/offline/prony"
SPECTRUM_TOPIC = "/nbvs/offline/spectrum"


def override_indenter(p: dict, recorded: Indenter) -> Indenter:
    """The recorded indenter with the parameters that are not 'as recorded' ('' / 0 / -1).

    AnalysisInputError (one line) for an invalid combination, e.g. a half-angle for a sphere.
    """
    return make_indenter(
        p["indenter"] or None,
        radius_m=p["tip_radius_m"] or None,
        half_angle_deg=p["half_angle_deg"] or None,
        punch_radius_m=p["punch_radius_m"] or None,
        poisson_ratio=None if p["poisson_ratio"] < -0.99 else p["poisson_ratio"],
        base=recorded,
    )


class BagAnalysis(Node):
    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__("bag_analysis", **node_kwargs)
        self.p = declare(self, PARAMS)
        if not self.p["bag_path"]:
            raise ParameterError(
                "parameter bag_analysis.bag_path is empty; pass "
                "--ros-args -p bag_path:=bags/<session id>"
            )
        self.pub_prony = self.create_publisher(PronySeries, PRONY_TOPIC, LATCHED_QOS.profile())
        self.pub_spec = self.create_publisher(
            ComplianceSpectrum, SPECTRUM_TOPIC, LATCHED_QOS.profile()
        )
        self.done = False
        self.failed = False
        self.timer = self.create_timer(0.01, self.run_once)

    def run_once(self) -> None:
        self.timer.cancel()
        try:
            self.analyse()
        except (BagError, AnalysisInputError, ValueError, OSError) as exc:
            self.get_logger().error(f"re-analysis failed: {exc}")
            self.failed = self.done = True
        except Exception as exc:  # noqa: BLE001 - a crafted bag must not hang the node
            # An exception escaping this timer callback is only logged by the executor
            # ("exception was never retrieved") and the node would never exit.
            self.get_logger().error(f"re-analysis failed: {one_line(exc)}")
            self.failed = self.done = True

    def analyse(self) -> None:
        loaded = load_session(self.p["bag_path"])
        for warning in loaded.warnings:
            self.get_logger().warning(warning)
        tip = override_indenter(self.p, loaded.session.tip)
        order = self.p["order"] if self.p["order"] != 0 else None
        result = reanalyze(loaded, order=order, method=self.p["method"] or None, tip=tip)
        sid = loaded.session.session_id
        prony = prony_message(result.fit.series, result.fit.method, sid, result.fit.rms_residual)
        set_prony_result(prony, result)
        self.pub_prony.publish(prony)
        self.pub_spec.publish(spectrum_message(result.spectrum, sid))
        self.get_logger().info(
            f"{sid}: order {result.fit.order} ({result.fit.method}), E(0) = "
            f"{result.instantaneous_modulus_Pa / 1e6:.4g} MPa, E(inf) = "
            f"{result.relaxed_modulus_Pa / 1e6:.4g} MPa"
        )
        for w in result.warnings:  # validity findings: "[code] message"
            self.get_logger().warning(f"{sid}: {w}")
        if self.p["report_dir"]:
            # matplotlib (~1 s), only with report_dir
            from ..report import build_report  # noqa: PLC0415

            loaded.session.analysis = result
            loaded.session.tip = result.indenter  # the report shows the indenter analysed
            path = build_report(loaded.session, self.p["report_dir"])
            self.get_logger().info(f"report written to {path}")
        self.done = not self.p["keep_alive"]


def main() -> int:
    return run_node(
        BagAnalysis, until=lambda node: node.done, status=lambda node: 1 if node.failed else 0
    )


if __name__ == "__main__":
    raise SystemExit(main())
