"""bag_analysis: offline re-analysis of a recorded session bag, as a node.

Reads ``bag_path`` (:func:`nbvs_ros.bag.session.load_session`), reruns the estimation with
the recorded settings unless ``order`` / ``method`` / ``tip_radius_m`` / ``poisson_ratio``
override them (:func:`nbvs_ros.bag.session.reanalyze`), latches the result on
``/nbvs/offline/prony`` and ``/nbvs/offline/spectrum`` and, with ``report_dir`` set, writes
the report there.  Exits when done unless ``keep_alive`` (so late subscribers get the
latched result).  ``nbvs analyze BAG_DIR`` is the same analysis from the command line.
"""

from __future__ import annotations

from nbvs_msgs.msg import ComplianceSpectrum, PronySeries
from rclpy.node import Node

from ..bag import BagError
from ..core.analysis import AnalysisInputError
from ..core.rig import Tip
from ..graph import LATCHED_QOS
from ..msgconv import prony_message, set_prony_result, spectrum_message
from .guard import one_line
from .params import Param, ParameterError, declare
from .runner import run_node

#: All read-only: the node analyses its bag once, right after start-up.
PARAMS = (
    Param("bag_path", "", "session bag directory to re-analyse", read_only=True),
    Param(
        "order",
        -1,
        "Prony order: -1 = as recorded, 0 = choose by BIC",
        min=-1,
        max=12,
        read_only=True,
    ),
    Param(
        "method",
        "",
        "'' = as recorded, or 'joint' / 'paper'",
        choices=("", "joint", "paper"),
        read_only=True,
    ),
    Param("tip_radius_m", 0.0, "tip radius R; 0 = as recorded", "m", 0.0, 1e-3, read_only=True),
    Param("poisson_ratio", -1.0, "Poisson ratio; -1 = as recorded", "", -1.0, 0.5, read_only=True),
    Param("report_dir", "", "write the report here ('' = no report)", read_only=True),
    Param("keep_alive", False, "stay up after publishing the result", read_only=True),
)
PRONY_TOPIC = "/nbvs/offline/prony"
SPECTRUM_TOPIC = "/nbvs/offline/spectrum"


class BagAnalysis(Node):
    def __init__(self) -> None:
        super().__init__("bag_analysis")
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
        from ..bag.session import load_session, reanalyze

        loaded = load_session(self.p["bag_path"])
        for warning in loaded.warnings:
            self.get_logger().warning(warning)
        tip = loaded.session.tip
        if self.p["tip_radius_m"] > 0 or self.p["poisson_ratio"] >= -0.99:
            tip = Tip(
                self.p["tip_radius_m"] or tip.radius_m,
                tip.poisson_ratio if self.p["poisson_ratio"] < -0.99 else self.p["poisson_ratio"],
            )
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
            from ..report import build_report

            loaded.session.analysis = result
            path = build_report(loaded.session, self.p["report_dir"])
            self.get_logger().info(f"report written to {path}")
        self.done = not self.p["keep_alive"]


def main() -> int:
    return run_node(
        BagAnalysis, until=lambda node: node.done, status=lambda node: 1 if node.failed else 0
    )


if __name__ == "__main__":
    raise SystemExit(main())
