"""The xy stage that carries the sample holder: positions, and static AO moves through nidaqmx.

ROS-free (the ``xy_stage`` node does the ROS side).  A stage holds two places, the soft
sample and the hard reference, each an (x, y) position in m.  The ``daq`` backend moves it by
writing static voltages V = position / gain (m/V) to the stage amplifier's AO channels, one
on-demand task per move (no sample clock: a software-timed write), through NI's own
``nidaqmx`` library: the local NI-DAQmx driver, or the NI gRPC Device Server when
``grpc_address`` is set (the simulated device ``nbvs sim-daq`` reads ao1 as the stage x input).
``nidaqmx`` is imported only when a move is made, so the sim path never needs it.
"""

from __future__ import annotations

import itertools
import math
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from ...core.model.rig import STAGE_GAIN_M_PER_V, STAGE_Z_GAIN_M_PER_V, SURFACES
from ..errors import BackendError
from .faults import daqmx_name

__all__ = [
    "MANUAL_NO_Z",
    "NO_Z_AXIS",
    "SURFACES",
    "DaqStage",
    "DaqStageConfig",
    "StageError",
    "StagePosition",
    "z_steps",
    "z_volts",
]


class StageError(BackendError):
    """A stage move failed; the message names the channel and the fix.

    ``code``: the DAQmx error code (negative) when NI-DAQmx reported one, else None.
    """

    def __init__(self, message: str, code: int | None = None) -> None:
        super().__init__(message)
        self.code = code


@dataclass(frozen=True)
class StagePosition:
    """Where the stage is (or goes): the surface under the tip, x, y and the height z (m).

    surface: 'soft', 'hard', or '' for a lateral position that is neither surface's place.
    z_m: sample height; larger z raises the sample toward the tip (smaller gap).
    """

    surface: str
    x_m: float
    y_m: float
    z_m: float = 0.0

    def describe(self) -> str:
        return f"the {self.surface} surface (x={self.x_m:.6g}, y={self.y_m:.6g} m)"

    def record(self) -> dict[str, float]:
        """``{x_m, y_m}`` for the session JSON."""
        return {"x_m": self.x_m, "y_m": self.y_m}


def stage_positions(
    soft_x_m: float, soft_y_m: float, hard_x_m: float, hard_y_m: float
) -> dict[str, StagePosition]:
    """The stage position of each surface; ValueError when both are the same place."""
    if (soft_x_m, soft_y_m) == (hard_x_m, hard_y_m):
        raise ValueError(
            f"the soft sample and the hard reference are both at x={soft_x_m:g}, "
            f"y={soft_y_m:g} m; give them different positions"
        )
    return {
        "soft": StagePosition("soft", float(soft_x_m), float(soft_y_m)),
        "hard": StagePosition("hard", float(hard_x_m), float(hard_y_m)),
    }


def physical_channel(device: str, channel: str) -> str:
    """``Dev1/ao1`` for ``channel`` ``ao1`` on ``device`` ``Dev1``; a full name is kept."""
    channel = channel.strip()
    return channel if "/" in channel or not channel else f"{device}/{channel}"


@dataclass(frozen=True)
class DaqStageConfig:
    """The stage amplifier's AO inputs.

    gain_m_per_V: stage travel per AO volt (m/V), the same for x and y.  y_channel empty:
    the stage has no y axis (a y position other than 0 is then refused).  z_channel: AO of
    the z positioner (sample height), empty = no z axis (z moves refused); z_gain_m_per_V:
    its travel per AO volt (m/V).
    """

    device: str = "Dev1"
    x_channel: str = "Dev1/ao1"
    y_channel: str = ""
    gain_m_per_V: float = STAGE_GAIN_M_PER_V
    ao_min_V: float = -10.0
    ao_max_V: float = 10.0
    grpc_address: str = ""
    timeout_s: float = 10.0
    z_channel: str = ""
    z_gain_m_per_V: float = STAGE_Z_GAIN_M_PER_V

    @property
    def channels(self) -> tuple[str, ...]:
        x = physical_channel(self.device, self.x_channel)
        y = physical_channel(self.device, self.y_channel)
        return (x, y) if y else (x,)

    @property
    def z_physical_channel(self) -> str:
        """The z AO's physical name ('' = no z axis)."""
        return physical_channel(self.device, self.z_channel)


#: The refusal of a z move on a daq stage without a z axis.
NO_Z_AXIS = (
    "this stage has no z axis; set z_channel (AO channel of the z positioner) and z_gain_m_per_v"
)
#: The refusal of a z move on the manual stage.
MANUAL_NO_Z = (
    "the manual stage has no z axis (the operator moves only x and y); use the sim or daq "
    "backend (with z_channel) for z moves"
)


def z_volts(cfg: DaqStageConfig, z_m: float) -> float:
    """AO volts of stage height ``z_m``: V = z / z_gain; StageError naming the fix."""
    if not cfg.z_channel.strip():
        raise StageError(NO_Z_AXIS)
    v = z_m / cfg.z_gain_m_per_V
    if not cfg.ao_min_V <= v <= cfg.ao_max_V:
        raise StageError(
            f"stage z = {z_m:g} m needs {v:.4g} V on {cfg.z_physical_channel}, outside its AO "
            f"range [{cfg.ao_min_V:g}, {cfg.ao_max_V:g}] V (z gain {cfg.z_gain_m_per_V:g} "
            "m/V); check z_min_m / z_max_m, z_gain_m_per_v or the ao range"
        )
    return v


def z_steps(z_from_m: float, z_to_m: float, speed_m_per_s: float, step_s: float) -> list[float]:
    """Heights of a software-timed z ramp, one every ``step_s``, ending at ``z_to_m``."""
    n = max(1, math.ceil(abs(z_to_m - z_from_m) / speed_m_per_s / step_s))
    return [z_from_m + (z_to_m - z_from_m) * (i + 1) / n for i in range(n)]


def stage_volts(cfg: DaqStageConfig, target: StagePosition) -> tuple[float, ...]:
    """AO volts per channel for ``target``: V = position / gain; StageError if out of range."""
    if not cfg.y_channel and target.y_m != 0.0:
        raise StageError(
            f"the {target.surface} position has y={target.y_m:g} m but xy_stage.y_channel is "
            "empty (no y axis); set y_channel or put both surfaces at y = 0"
        )
    coords = (target.x_m, target.y_m)[: len(cfg.channels)]
    volts = tuple(c / cfg.gain_m_per_V for c in coords)
    for chan, axis, c, v in zip(cfg.channels, "xy", coords, volts, strict=False):
        if not cfg.ao_min_V <= v <= cfg.ao_max_V:
            raise StageError(
                f"stage {axis} = {c:g} m needs {v:.4g} V on {chan}, outside its AO range "
                f"[{cfg.ao_min_V:g}, {cfg.ao_max_V:g}] V (gain {cfg.gain_m_per_V:g} m/V); "
                "check the positions, stage_gain_m_per_v or the ao range"
            )
    return volts


_TASK_NUMBERS = itertools.count()


class DaqStage:
    """Moves the stage by static AO writes, one short on-demand task per move."""

    def __init__(self, cfg: DaqStageConfig) -> None:
        self.cfg = cfg

    @property
    def transport(self) -> str:
        return f"grpc {self.cfg.grpc_address}" if self.cfg.grpc_address else "local NI-DAQmx"

    def move(self, target: StagePosition) -> tuple[float, ...]:
        """Write the AO volts of ``target`` (returned, V); StageError naming the cause."""
        volts = stage_volts(self.cfg, target)
        self._write(self.cfg.channels, [volts])
        return volts

    def move_z(
        self, z_from_m: float, z_to_m: float, speed_m_per_s: float, step_s: float = 0.02
    ) -> float:
        """Ramp the z AO from ``z_from_m`` to ``z_to_m`` at ``speed_m_per_s`` (software-timed
        static writes every ``step_s`` in one task); the final volts, or StageError."""
        heights = z_steps(z_from_m, z_to_m, speed_m_per_s, step_s)
        volts = [(z_volts(self.cfg, z),) for z in heights]  # every step checked first
        self._write((self.cfg.z_physical_channel,), volts, step_s)
        return volts[-1][0]

    def _write(
        self,
        channels: Sequence[str],
        steps: Sequence[tuple[float, ...]],
        step_s: float = 0.0,
    ) -> None:
        """Write each of ``steps`` (volts per channel) in one on-demand task, ``step_s`` apart."""
        try:
            # optional 'daq' extra
            import nidaqmx  # noqa: PLC0415
            import nidaqmx.errors  # noqa: PLC0415
        except ImportError as exc:
            raise StageError(
                f"the daq stage backend needs the nidaqmx library ({exc}); install the "
                "'daq' extra: pip install 'nbvs_ros[daq]'"
            ) from None
        # Task name == gRPC session name (nidaqmx refuses others); unique per process and
        # move, so a task left on a server by a crashed client is never attached to.
        name = f"nbvs_xy_stage_{os.getpid()}_{next(_TASK_NUMBERS)}"
        channel: Any = None
        try:
            if self.cfg.grpc_address:
                import grpc  # noqa: PLC0415 - optional 'daq' extra

                channel = grpc.insecure_channel(self.cfg.grpc_address)
                task = nidaqmx.Task(name, grpc_options=nidaqmx.GrpcSessionOptions(channel, name))
            else:
                task = nidaqmx.Task(name)
            with task:
                for chan in channels:
                    task.ao_channels.add_ao_voltage_chan(
                        chan, min_val=self.cfg.ao_min_V, max_val=self.cfg.ao_max_V
                    )
                for i, volts in enumerate(steps):
                    if i:
                        time.sleep(step_s)
                    data = volts[0] if len(volts) == 1 else list(volts)
                    task.write(data, auto_start=True, timeout=self.cfg.timeout_s)
                task.stop()  # an on-demand AO keeps its last value after the task ends
        except nidaqmx.errors.DaqError as exc:
            raise StageError(
                self._fault_text(exc.error_code, str(exc), channels), exc.error_code
            ) from None
        except nidaqmx.errors.RpcError as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise StageError(
                f"stage AO {', '.join(channels)}: the NI gRPC Device Server at "
                f"{self.cfg.grpc_address} failed ({first}); is it running? check "
                "xy_stage.grpc_address"
            ) from None
        finally:
            if channel is not None:
                channel.close()

    def _fault_text(self, code: int, text: str, channels: Sequence[str]) -> str:
        first = text.strip().splitlines()[0] if text.strip() else "no message"
        chans = ", ".join(channels)
        hint = _HINTS.get(daqmx_name(code), "see the NI-DAQmx error code")
        return f"stage AO {chans} ({self.transport}): DAQmx error {code}: {first}; {hint}"


#: One fix per DAQmx error (DAQmxErrors member name) a stage move is likely to meet.
_HINTS = {
    "INVALID_DEVICE_ID": "the device does not exist: check xy_stage.device and the channel names",
    "PHYSICAL_CHAN_DOES_NOT_EXIST": "no such physical channel: check xy_stage.x_channel / "
    "y_channel / z_channel",
    "INVALID_AO_DATA_WRITE": "the value is outside the AO range: check the positions and "
    "stage_gain_m_per_v",
    "INVALID_ATTRIBUTE_VALUE": "a setting is out of range: check xy_stage.ao_min_v / ao_max_v",
    "PAL_RESOURCE_RESERVED": "the AO channels are reserved by another task: put the stage on "
    "channels another task does not use (or another device)",
}
