"""DAQmx errors of the rig's DAQ: :class:`DaqFault` and the one-line fix for each code.

ROS-free.  Codes are NI's: :class:`nidaqmx.error_codes.DAQmxErrors`, looked up by member
name when a fault is judged (the library is imported then, never at import time, so the core
and the sim path do not load it).  Every ``nidaqmx`` error becomes a :class:`DaqFault`
(:func:`as_fault`): the DAQmx code, the channel, NI's first message line and a fix.
"""

from __future__ import annotations

import re

from ..errors import BackendError

#: Where the rig's DAQ settings live (named in every fix).
CONFIG_FILE = "config/daq_rig.yaml"


def daqmx_code(name: str) -> int:
    """The code of ``nidaqmx.error_codes.DAQmxErrors.<name>`` (negative)."""
    from nidaqmx.error_codes import DAQmxErrors  # noqa: PLC0415 - optional 'daq' extra

    return int(DAQmxErrors[name].value)


def daqmx_name(code: int) -> str:
    """The DAQmxErrors member name of ``code`` ('' for a code the library does not know)."""
    from nidaqmx.error_codes import DAQmxErrors  # noqa: PLC0415 - optional 'daq' extra

    try:
        return DAQmxErrors(code).name
    except ValueError:
        return ""


class DaqFault(BackendError):
    """A DAQmx error: ``code`` (None for a transport error), ``channel``, one-line message."""

    def __init__(self, code: int | None, channel: str, message: str, fix: str) -> None:
        self.code, self.channel, self.reason, self.fix = code, channel, message, fix
        what = f"DAQmx error {code}" if code is not None else "NI-DAQmx transport error"
        super().__init__(f"{what} on {channel}: {message}; fix: {fix}")


def fix_for(code: int | None, grpc_address: str, device: str, rpc_status: str = "") -> str:
    """The one-line fix for DAQmx error ``code`` (or, code None, gRPC status ``rpc_status``)
    on a DAQ reached at ``grpc_address`` ('' = the local driver) with device ``device``."""
    where = CONFIG_FILE
    if code is None:
        if rpc_status == "UNIMPLEMENTED":
            return "the gRPC server lacks this call: upgrade the NI gRPC Device Server"
        return (
            f"start the NI gRPC Device Server (or `nbvs sim-daq`) at {grpc_address}, or "
            f"set grpc_address in {where} ('' = the local NI-DAQmx driver)"
            if grpc_address
            else "install and start the NI-DAQmx driver, or set grpc_address in " + where
        )
    name = daqmx_name(code)
    if name in ("INVALID_AO_DATA_WRITE", "INVALID_ATTRIBUTE_VALUE"):
        return (
            "lower the amplitude, or raise ao_max_v / lower ao_min_v (within the amplifier's "
            f"input range and the board's) in {where}"
        )
    if name in ("GEN_STOPPED_TO_PREVENT_REGEN_OF_OLD_SAMPLES", "DAC_UNDERFLOW"):
        return (
            f"the commands came too late: raise prefill_blocks or output_buffer_samples in "
            f"{where}, or lower the sample rate"
        )
    if name == "NO_MORE_SPACE":
        return f"raise output_buffer_samples or lower prefill_blocks in {where}"
    if name == "SAMPLES_NOT_YET_AVAILABLE":
        return (
            f"AI samples did not arrive: check the AI clock (/{device}/ao/SampleClock) and "
            f"the wiring, or raise read_timeout_s in {where}"
        )
    if name == "SAMPLES_NO_LONGER_AVAILABLE":
        return f"AI was read too late: raise input_buffer_samples in {where}"
    if name in ("INVALID_DEVICE_ID", "PHYSICAL_CHAN_DOES_NOT_EXIST"):
        return (
            f"check device / ao_channel / ai_channel / latency_ai_channel in {where} against "
            "NI MAX (or the simulated device)"
        )
    return f"see NI-DAQmx error {code} in NI's error reference"


def fault(name: str, channel: str, message: str, grpc_address: str, device: str) -> DaqFault:
    """The :class:`DaqFault` of DAQmx error ``DAQmxErrors.<name>`` found by this code."""
    code = daqmx_code(name)
    return DaqFault(code, channel, message, fix_for(code, grpc_address, device))


def _channel_in(message: str, default: str) -> str:
    """The channel a DAQmx message names ('Channel Name: x' / 'Physical Channel Name: x')."""
    m = re.search(r"(?:Physical )?Channel Name:\s*(\S+)", message)
    if not m:
        return default
    return m.group(1) if "/" in m.group(1) or not default.endswith(m.group(1)) else default


def as_fault(exc: BaseException, channel: str, grpc_address: str, device: str) -> DaqFault:
    """The :class:`DaqFault` of a ``nidaqmx`` exception raised while working on ``channel``."""
    import nidaqmx.errors  # noqa: PLC0415 - optional 'daq' extra

    text = str(exc)
    first = next((ln.strip() for ln in text.splitlines() if ln.strip()), type(exc).__name__)
    if isinstance(exc, nidaqmx.errors.RpcError):
        status = getattr(getattr(exc, "rpc_code", None), "name", "")
        first = first.removeprefix(f"StatusCode.{status}: ") if status else first
        return DaqFault(
            None,
            channel,
            f"gRPC {status or 'error'}: {first}",
            fix_for(None, grpc_address, device, status),
        )
    code = getattr(exc, "error_code", None)
    code = int(code) if isinstance(code, int) else None
    return DaqFault(code, _channel_in(text, channel), first, fix_for(code, grpc_address, device))
