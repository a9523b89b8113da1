"""The rig side of the command stream, written once for sim_plant and daq_rig.

Both nodes take the same place in the graph: command blocks (V at the piezo) in on
``/nbvs/piezo/command``, one photodiode block (V) out on ``/nbvs/raw/photodiode`` per command
block, with the same run id, indices, window and last flag (the driver's acknowledgements).
:class:`RigNode` holds everything they share; each node adds only how it plays a block, how
it stops a run and how it records the photodiode alone.

* Stream checks of every command block: a run commanded before the node started is ignored
  (history replayed to a late node; one warning per run), a refused run stays refused, the
  block's sample rate must be the node's, block 0 starts a run at sample 0 and every later
  block must continue it without a gap.
* A refusal is one log line ``run <id> refused: <why> (<what was done to the output>)`` and
  one fault on ``/nbvs/rig/fault``, JSON ``{run_id, node, message, daqmx_error_code,
  channel}`` (code and channel from a DAQ fault, else null and ''), so the driver fails the
  run at once with the cause instead of waiting for acknowledgements.  A block that raises
  (a DAQ fault, or any other error) ends the run the same way.  The node stays up.
* The watchdog: a run whose commands stop for ``watchdog_s`` is ended and its output ramped
  to 0 V, as a DAQ output watchdog would; so is a run playing at shutdown.
* ``/nbvs/rig/acquire`` (nbvs_msgs/AcquireSignal): refused while a run plays; the one request
  check (a safe run id, a rate in (0, ``max_acquire_rate_hz``], a sample count in [1,
  ``max_acquire_samples``]); the record as one SignalBlock in V; every refusal or failure
  answered in one line.
* The rig description latched on ``/nbvs/rig/info`` (JSON), with the acquire limits.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from nbvs_msgs.msg import SignalBlock
from nbvs_msgs.srv import AcquireSignal
from numpy.typing import NDArray
from rclpy.node import Node
from std_msgs.msg import String

from ..core.physics.at_rest import AcquireLimits
from ..graph import BLOCK_QOS, COMMAND_QOS, EVENT_QOS, LATCHED_QOS, Topics
from ..ids import InvalidIdError, check_id
from ..msgconv import derived_block, make_block
from .defaults import RigSideDefaults
from .guard import guarded_service
from .params import Param, declare, field_param

_D = RigSideDefaults()
_LIMITS = AcquireLimits()
#: The parameters every rig node has (``watchdog_s`` is read when used; the acquire limits
#: are latched in the rig info, so a node declares them read-only).
RIG_PARAMS = (
    Param(
        "watchdog_s",
        _D.watchdog_s,
        "ramp to 0 V when a run's commands stop this long",
        "s",
        0.05,
        600.0,
    ),
    field_param(
        _LIMITS,
        "max_acquire_rate_Hz",
        "highest sample rate of /nbvs/rig/acquire (the photodiode ADC: a DAQ's AI "
        "single-channel rate)",
        "Hz",
        1.0,
        1e8,
    ),
    field_param(
        _LIMITS,
        "max_acquire_samples",
        "largest n_samples of /nbvs/rig/acquire (a simulated rig: also the most plant "
        "samples it simulates for one record)",
        min=1,
        max=100_000_000,
    ),
)
#: Acquires of at least this many samples are logged at info level (others at debug: the
#: short readings of an approach or a ramp come by the hundred).
LOGGED_ACQUIRE_SAMPLES = 10_000


def acquire_request_problem(req: Any, max_rate_Hz: float, max_samples: int) -> str | None:
    """Why an AcquireSignal request is refused (one line naming the fix), or None."""
    try:  # the id names the record and goes into log lines
        check_id(req.run_id, "run_id")
    except InvalidIdError as exc:
        return str(exc)
    rate, n = float(req.sample_rate_hz), int(req.n_samples)
    if not math.isfinite(rate) or not 0 < rate <= max_rate_Hz:
        return (
            f"sample_rate_hz = {rate:g} Hz is outside (0, {max_rate_Hz:g}] Hz "
            "(max_acquire_rate_hz); give a rate in that range"
        )
    if not 1 <= n <= max_samples:
        return (
            f"n_samples = {n} is outside [1, {max_samples}] (max_acquire_samples); "
            "give a sample count in that range"
        )
    return None


@dataclass(frozen=True, eq=False)
class Recorded:
    """A node's photodiode record for ``/nbvs/rig/acquire``: volts, contact, a log note."""

    photodiode_V: NDArray[np.float64]
    in_contact: bool
    note: str


class RigNode(Node):
    """The shared rig side (see the module docstring); subclasses implement the hooks.

    Hooks: :attr:`playing`, :meth:`play`, :meth:`stop_run`, :meth:`record` and, optionally,
    :meth:`rig_surface`, :meth:`extra_acquire_problem`.  A subclass builds itself after
    ``super().__init__`` and calls :meth:`serve` last.
    """

    #: Exceptions of :meth:`play` / :meth:`record` that are the rig's faults (their text is
    #: the message; ``code`` and ``channel`` attributes, if any, go into the fault JSON).
    FAULTS: tuple[type[Exception], ...] = ()
    #: How the node says a run is under way ("run r1 is playing").
    RUN_VERB = "playing"

    def __init__(self, name: str, params: Sequence[Param], **node_kwargs: Any) -> None:
        super().__init__(name, **node_kwargs)
        self.p = declare(self, params)
        self.run_id = ""
        self.broken_run = ""  # a refused run: its later blocks are dropped
        self.stale_run = ""  # the last run ignored as commanded before this node started
        self.next_index = 0
        self.last_command_t = 0.0
        self.started_ns = 0

    def serve(self, info: dict[str, Any]) -> None:
        """Latch ``info`` (plus the acquire limits) and start serving the rig's topics."""
        self.pub = self.create_publisher(SignalBlock, Topics.PHOTODIODE, BLOCK_QOS.profile())
        self.pub_fault = self.create_publisher(String, Topics.RIG_FAULT, EVENT_QOS.profile())
        self.pub_info = self.create_publisher(String, Topics.RIG_INFO, LATCHED_QOS.profile())
        info = {
            **info,
            "acquire": True,
            "max_acquire_rate_hz": self.p["max_acquire_rate_hz"],
            "max_acquire_samples": self.p["max_acquire_samples"],
        }
        self.pub_info.publish(String(data=json.dumps(info)))
        self.started_ns = self.get_clock().now().nanoseconds
        self.create_subscription(
            SignalBlock, Topics.COMMAND, self.on_command, COMMAND_QOS.profile()
        )
        self.create_timer(0.1, self.watchdog)
        self.create_service(AcquireSignal, Topics.RIG_ACQUIRE, self.on_acquire)

    # -- hooks ------------------------------------------------------------------------------
    @property
    def sample_rate_Hz(self) -> float:
        """The rate the node plays at (Hz): a run at another rate is refused."""
        raise NotImplementedError

    @property
    def playing(self) -> bool:
        """A run is under way (its output is not idle at 0 V)."""
        raise NotImplementedError

    def play(self, msg: SignalBlock) -> list[tuple[SignalBlock, NDArray[np.float64]]]:
        """Play command block ``msg`` (checked: in order, at the node's rate; block 0 begins
        a run); the (command block, photodiode V) pairs to answer now, in order."""
        raise NotImplementedError

    def stop_run(self) -> str:
        """End the run under way, its output ramped to 0 V; what was done, for the log."""
        raise NotImplementedError

    def record(self, req: Any) -> Recorded:
        """The photodiode alone for an accepted acquire request (between runs)."""
        raise NotImplementedError

    def rig_surface(self) -> str | None:
        """The surface the rig reports on its blocks (None: the command's)."""
        return None

    def extra_acquire_problem(self, req: Any) -> str | None:
        """A node's own reason to refuse an acquire request (one line), or None."""
        return None

    # -- the command stream -----------------------------------------------------------------
    def stream_problem(self, msg: SignalBlock) -> str | None:
        """Why command block ``msg`` cannot be played (another rate, a gap), or None."""
        rate = self.sample_rate_Hz
        if abs(msg.sample_rate_hz - rate) > 1e-9 * rate:
            # Playing at another rate would stretch time: every tau off by the ratio.
            name = self.get_name()
            return (
                f"run {msg.run_id} is commanded at {msg.sample_rate_hz:g} Hz but {name} runs "
                f"at {rate:g} Hz; set the same sample_rate_hz for z_piezo_driver and {name}"
            )
        if msg.block_index == 0:
            ok = msg.first_sample_index == 0
        else:
            ok = self.playing and (msg.run_id, msg.first_sample_index) == (
                self.run_id,
                self.next_index,
            )
        if not ok:
            return (
                f"command gap: expected {self.run_id} sample {self.next_index}, got "
                f"{msg.run_id} sample {msg.first_sample_index}"
            )
        return None

    def on_command(self, msg: SignalBlock) -> None:
        if msg.run_id == self.broken_run:
            return
        stamp_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        if stamp_ns < self.started_ns:  # history replayed to a late node: never play it
            if msg.run_id != self.stale_run:
                self.stale_run = msg.run_id
                self.get_logger().warning(
                    f"ignoring run {msg.run_id}: commanded before this node started"
                )
            return
        why = self.stream_problem(msg)
        if why is not None:
            self.fail(msg.run_id, why)
            return
        if msg.block_index == 0:
            self.run_id, self.next_index = msg.run_id, 0
            self.get_logger().info(f"run {msg.run_id}: playing")
        try:
            done = self.play(msg)
        except self.FAULTS as fault:
            self.fail(msg.run_id, str(fault), fault)
            return
        except Exception as exc:  # noqa: BLE001 - any failure must still ramp the output
            self.fail(
                msg.run_id, f"internal error in {self.get_name()}: {type(exc).__name__}: {exc}"
            )
            return
        self.next_index += len(msg.data)
        self.last_command_t = time.monotonic()
        surface = self.rig_surface()
        for cmd, volts in done:
            self.pub.publish(
                derived_block(
                    cmd, "photodiode", "V", volts, surface=surface,
                    stamp=self.get_clock().now().to_msg(),
                )
            )  # fmt: skip

    def watchdog(self) -> None:
        if not self.playing or time.monotonic() - self.last_command_t < self.p["watchdog_s"]:
            return
        self.fail(
            self.run_id,
            f"command stream of run {self.run_id} stopped for > {self.p['watchdog_s']:g} s at "
            f"sample {self.next_index} (driver gone?)",
        )

    def before_shutdown(self) -> None:
        if self.playing:
            self.fail(self.run_id, f"shutting down during run {self.run_id}")

    def fail(self, run_id: str, why: str, fault: Exception | None = None) -> None:
        """Refuse ``run_id`` (ending it, output ramped to 0 V, if it is the one playing): one
        log line and the fault JSON for the driver; its later blocks are dropped."""
        done = self.stop_run() if self.playing and run_id == self.run_id else ""
        self.broken_run = run_id
        self.get_logger().error(f"run {run_id} refused: {why}" + (f" ({done})" if done else ""))
        code = getattr(fault, "code", None)
        fault_json = {
            "run_id": run_id,
            "node": self.get_name(),
            "message": why,
            "daqmx_error_code": code if isinstance(code, int) else None,
            "channel": str(getattr(fault, "channel", "") or ""),
        }
        self.pub_fault.publish(String(data=json.dumps(fault_json)))

    # -- /nbvs/rig/acquire ------------------------------------------------------------------
    def acquire_problem(self, req: Any) -> str | None:
        """Why ``req`` is refused (one line), or None."""
        if self.playing:
            return f"run {self.run_id} is {self.RUN_VERB}; acquire the photodiode between runs"
        why = acquire_request_problem(
            req, self.p["max_acquire_rate_hz"], self.p["max_acquire_samples"]
        )
        return why if why is not None else self.extra_acquire_problem(req)

    @guarded_service("acquire")
    def on_acquire(self, req: Any, resp: Any) -> Any:
        """The photodiode alone between runs, the drive held; one line for any refusal."""
        log = self.get_logger()
        try:
            why = self.acquire_problem(req)
            if why is not None:
                resp.success, resp.message = False, why
                log.warning(f"acquire refused: {why}")
                return resp
            rec = self.record(req)
        except self.FAULTS as fault:
            resp.success, resp.message = False, f"acquire failed: {fault}"
            log.error(resp.message)
            return resp
        except Exception as exc:  # noqa: BLE001 - answer, never die
            resp.success = False
            resp.message = (
                f"acquire failed: internal error in {self.get_name()}: {type(exc).__name__}: {exc}"
            )
            log.error(resp.message)
            return resp
        rate, n = float(req.sample_rate_hz), int(req.n_samples)
        resp.record = make_block(
            req.run_id, "photodiode", "V", rec.photodiode_V, first_sample_index=0,
            sample_rate_hz=rate, block_index=0, last=True, record_start_index=0,
            record_length=n, surface=self.rig_surface() or "",
            stamp=self.get_clock().now().to_msg(),
        )  # fmt: skip
        resp.in_contact = bool(rec.in_contact)
        resp.success = True
        resp.message = f"acquired {n} samples at {rate:g} Hz ({n / rate:g} s): {rec.note}"
        (log.info if n >= LOGGED_ACQUIRE_SAMPLES else log.debug)(f"{req.run_id}: {resp.message}")
        return resp
