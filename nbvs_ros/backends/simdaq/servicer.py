"""The gRPC face of the simulated board: ``nidaqmx_grpc.NiDAQmx`` RPCs <-> :class:`.Device`.

:class:`SimDaqServicer` subclasses the servicer generated from NI's ``nidaqmx.proto``
(``nidaqmx._stubs.nidaqmx_pb2_grpc.NiDAQmxServicer``, shipped in the nidaqmx wheel).  The
RPCs in :data:`IMPLEMENTED` talk to the device; every other RPC of the service (read from the
service descriptor, not listed by hand) answers ``UNIMPLEMENTED`` with its name in the
details.  Note that the nidaqmx library replaces the details of an UNIMPLEMENTED status by
its own sentence ("This operation is not supported by the NI gRPC Device Server being used")
and raises ``nidaqmx.errors.RpcError``; the RPC's name stays on the chained ``grpc.RpcError``
(``err.__context__.details()``) and in the server's log line.

Enum request fields come in a oneof (``x`` or ``x_raw``); the library sends ``x_raw`` and
reads int32 attributes from ``value_raw`` (see ``nidaqmx/_grpc_interpreter.py``).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

import numpy as np
from nidaqmx._stubs import nidaqmx_pb2 as pb
from nidaqmx._stubs import nidaqmx_pb2_grpc as pb_grpc
from nidaqmx.utils import flatten_channel_string, unflatten_channel_string
from session_pb2 import Session

from . import constants as C
from .device import Device
from .errors import DaqmxError, error_string
from .rpc import call_active, handler, unimplemented
from .tasks import Task, Timing

log = logging.getLogger("nbvs.sim_daq")

#: the driver version the device reports (>= 24.5 selects the library's current read path)
DRIVER_VERSION = (25, 5, 0)

_GROUPS = ("Task", "Chan", "Timing", "Trig", "Write", "Read", "Buffer")
_TYPES = ("Bool", "Double", "Int32", "String", "UInt32", "UInt64")

Getter = Callable[[Device, Task, list], Any]
Setter = Callable[[Device, Task, list, Any], None]


def _enum(req, name: str) -> int:
    """The value of an enum oneof field (``name`` or ``name_raw``)."""
    which = req.WhichOneof(f"{name}_enum")
    return int(getattr(req, which)) if which else 0


def _attr(req) -> int:
    return _enum(req, "attribute")


def _timing(t: Task) -> Timing:
    if t.timing is None:
        raise DaqmxError(
            "ATTRIBUTE_NOT_SUPPORTED_IN_TASK_CONTEXT",
            "The task has no sample clock timing (on-demand); call CfgSampClkTiming first",
            f"Task Name: {t.name}",
        )
    return t.timing


def _set_timing(t: Task, **kw) -> None:
    tm = t.timing or Timing(1000.0, "", C.FINITE, 1000)
    for k, v in kw.items():
        setattr(tm, k, v)
    t.timing = tm


def _out_buf(d: Device, t: Task) -> int:
    if t.out_buf_size:
        return t.out_buf_size
    return t.out_buf_user or 0


# -- the attribute table: (group, id) -> getter / setter ---------------------------------------
GETTERS: dict[tuple[str, int], Getter] = {
    ("Task", C.TASK_NAME): lambda d, t, ch: t.name,
    ("Task", C.TASK_CHANNELS): lambda d, t, ch: flatten_channel_string(t.chan_names()),
    ("Task", C.TASK_NUM_CHANS): lambda d, t, ch: len(t.channels),
    ("Task", C.TASK_DEVICES): lambda d, t, ch: d.board.name if t.channels else "",
    ("Task", C.TASK_NUM_DEVICES): lambda d, t, ch: 1 if t.channels else 0,
    ("Chan", C.CHAN_TYPE): lambda d, t, ch: C.CHAN_AI if ch[0].kind == "ai" else C.CHAN_AO,
    ("Chan", C.CHAN_PHYSICAL): lambda d, t, ch: flatten_channel_string([c.physical for c in ch]),
    ("Chan", C.CHAN_DESCR): lambda d, t, ch: "",
    ("Chan", C.AI_MAX): lambda d, t, ch: ch[0].max_V,
    ("Chan", C.AI_MIN): lambda d, t, ch: ch[0].min_V,
    ("Chan", C.AI_RNG_HIGH): lambda d, t, ch: ch[0].range_V,
    ("Chan", C.AI_RNG_LOW): lambda d, t, ch: -ch[0].range_V,
    ("Chan", C.AI_TERM_CFG): lambda d, t, ch: (
        C.TERM_DIFF if ch[0].terminal_config == C.TERM_DEFAULT else ch[0].terminal_config
    ),
    ("Chan", C.AI_MEAS_TYPE): lambda d, t, ch: C.USAGE_VOLTAGE,
    ("Chan", C.AI_VOLTAGE_UNITS): lambda d, t, ch: C.VOLTS,
    ("Chan", C.AO_MAX): lambda d, t, ch: ch[0].max_V,
    ("Chan", C.AO_MIN): lambda d, t, ch: ch[0].min_V,
    ("Chan", C.AO_DAC_RNG_HIGH): lambda d, t, ch: ch[0].range_V,
    ("Chan", C.AO_DAC_RNG_LOW): lambda d, t, ch: -ch[0].range_V,
    ("Chan", C.AO_OUTPUT_TYPE): lambda d, t, ch: C.USAGE_VOLTAGE,
    ("Chan", C.AO_VOLTAGE_UNITS): lambda d, t, ch: C.VOLTS,
    ("Timing", C.SAMP_CLK_RATE): lambda d, t, ch: _timing(t).rate_Hz,
    ("Timing", C.SAMP_CLK_SRC): lambda d, t, ch: (
        _timing(t).source or f"/{d.board.name}/{t.kind or 'ai'}/SampleClock"
    ),
    ("Timing", C.SAMP_CLK_ACTIVE_EDGE): lambda d, t, ch: _timing(t).active_edge,
    ("Timing", C.SAMP_CLK_MAX_RATE): lambda d, t, ch: (
        d.board.ao_max_rate_Hz if t.kind == "ao" else d.board.ai_max_single_rate_Hz
    ),
    ("Timing", C.SAMP_QUANT_SAMP_MODE): lambda d, t, ch: _timing(t).mode,
    ("Timing", C.SAMP_QUANT_SAMP_PER_CHAN): lambda d, t, ch: _timing(t).samps_per_chan,
    ("Timing", C.SAMP_TIMING_TYPE): lambda d, t, ch: C.SAMPLE_CLOCK if t.timed else C.ON_DEMAND,
    ("Trig", C.START_TRIG_TYPE): lambda d, t, ch: (
        C.TRIG_DIGITAL_EDGE if t.start_trigger else C.TRIG_NONE
    ),
    ("Trig", C.START_TRIG_DIG_EDGE_SRC): lambda d, t, ch: t.start_trigger or "",
    ("Trig", C.START_TRIG_DIG_EDGE_EDGE): lambda d, t, ch: C.RISING,
    ("Write", C.WRITE_REGEN_MODE): lambda d, t, ch: t.regen,
    ("Write", C.WRITE_TOTAL_GENERATED): lambda d, t, ch: d.generated(t),
    ("Write", C.WRITE_SPACE_AVAIL): lambda d, t, ch: max(
        0, _out_buf(d, t) - ((t.buffer.written if t.buffer else 0) - d.generated(t))
    ),
    ("Write", C.WRITE_CURR_WRITE_POS): lambda d, t, ch: t.buffer.written if t.buffer else 0,
    ("Write", C.WRITE_NUM_CHANS): lambda d, t, ch: len(t.channels),
    ("Read", C.READ_CHANNELS_TO_READ): lambda d, t, ch: flatten_channel_string(t.chan_names()),
    ("Read", C.READ_AVAIL_SAMP_PER_CHAN): lambda d, t, ch: d.available(t),
    ("Read", C.READ_TOTAL_ACQUIRED): lambda d, t, ch: d.available(t) + t.read_pos,
    ("Read", C.READ_CURR_READ_POS): lambda d, t, ch: t.read_pos,
    ("Read", C.READ_ALL_AVAIL_SAMP): lambda d, t, ch: t.read_all_avail,
    ("Read", C.READ_NUM_CHANS): lambda d, t, ch: len(t.channels),
    ("Read", C.READ_DEFAULT_NUM_SAMPS): lambda d, t, ch: (
        _timing(t).samps_per_chan - t.read_pos
        if t.timing is not None and t.timing.mode == C.FINITE and not t.read_all_avail
        else d.available(t)
    ),
    ("Buffer", C.BUF_INPUT_SIZE): lambda d, t, ch: t.input_buf_size(),
    ("Buffer", C.BUF_OUTPUT_SIZE): lambda d, t, ch: _out_buf(d, t),
    ("Buffer", C.BUF_OUTPUT_ONBRD_SIZE): lambda d, t, ch: 8191,
}


def _set_regen(d: Device, t: Task, ch: list, v: Any) -> None:
    if v not in (C.ALLOW_REGENERATION, C.DONT_ALLOW_REGENERATION):
        raise DaqmxError(
            "INVALID_ATTRIBUTE_VALUE", "Property: DAQmx_Write_RegenMode", f"Requested Value: {v}"
        )
    t.regen = int(v)


def _set_buf(which: str) -> Setter:
    def setter(d: Device, t: Task, ch: list, v: Any) -> None:
        if t.state != "idle":
            raise DaqmxError("CAN_NOT_PERFORM_OP_WHILE_TASK_RUNNING", f"Task Name: {t.name}")
        setattr(t, which, int(v))

    return setter


SETTERS: dict[tuple[str, int], Setter] = {
    ("Write", C.WRITE_REGEN_MODE): _set_regen,
    ("Buffer", C.BUF_INPUT_SIZE): _set_buf("in_buf_user"),
    ("Buffer", C.BUF_OUTPUT_SIZE): _set_buf("out_buf_user"),
    ("Read", C.READ_ALL_AVAIL_SAMP): lambda d, t, ch, v: setattr(t, "read_all_avail", bool(v)),
    ("Timing", C.SAMP_CLK_RATE): lambda d, t, ch, v: _set_timing(t, rate_Hz=float(v)),
    ("Timing", C.SAMP_CLK_SRC): lambda d, t, ch, v: _set_timing(t, source=str(v)),
    ("Timing", C.SAMP_QUANT_SAMP_MODE): lambda d, t, ch, v: _set_timing(t, mode=int(v)),
    ("Timing", C.SAMP_QUANT_SAMP_PER_CHAN): lambda d, t, ch, v: _set_timing(
        t, samps_per_chan=int(v)
    ),
    ("Trig", C.START_TRIG_DIG_EDGE_SRC): lambda d, t, ch, v: setattr(t, "start_trigger", str(v)),
}
# attributes a client may set that change nothing in the simulation (kept for read-back)
_STORED = {
    ("Write", C.WRITE_RELATIVE_TO),
    ("Write", C.WRITE_WAIT_MODE),
    ("Read", C.READ_RELATIVE_TO),
    ("Read", C.READ_OFFSET),
    ("Read", C.READ_WAIT_MODE),
    ("Chan", C.CHAN_DESCR),
}


def _unsupported(group: str, attr: int, t: Task) -> DaqmxError:
    return DaqmxError(
        "ATTRIBUTE_NOT_SUPPORTED_IN_TASK_CONTEXT",
        f"Property: 0x{attr:X} ({group} attribute; not modelled by the simulated device)",
        f"Task Name: {t.name}",
    )


class SimDaqServicer(pb_grpc.NiDAQmxServicer):
    """RPC handlers; each returns a response message or raises :class:`DaqmxError`."""

    def __init__(self, device: Device) -> None:
        self.device = device
        device.call_active = call_active

    # -- system, device, errors ---------------------------------------------------------------
    def GetSystemInfoAttributeUInt32(self, req, ctx):
        vals = dict(
            zip(
                (C.SYS_DRIVER_MAJOR, C.SYS_DRIVER_MINOR, C.SYS_DRIVER_UPDATE),
                DRIVER_VERSION,
                strict=True,
            )
        )
        if _attr(req) not in vals:
            raise DaqmxError(
                "ATTRIBUTE_NOT_SUPPORTED_IN_TASK_CONTEXT", f"Property: 0x{_attr(req):X}"
            )
        return pb.GetSystemInfoAttributeUInt32Response(value=vals[_attr(req)])

    def GetSystemInfoAttributeString(self, req, ctx):
        if _attr(req) != C.SYS_DEV_NAMES:
            raise DaqmxError(
                "ATTRIBUTE_NOT_SUPPORTED_IN_TASK_CONTEXT", f"Property: 0x{_attr(req):X}"
            )
        return pb.GetSystemInfoAttributeStringResponse(value=self.device.board.name)

    def _device_attr(self, req) -> Any:
        b = self.device.board
        if req.device_name.lower() != b.name.lower():
            raise DaqmxError("INVALID_DEVICE_ID", f"Device Specified: {req.device_name}")
        table = {
            C.DEV_PRODUCT_TYPE: b.product_type,
            C.DEV_IS_SIMULATED: True,
            C.DEV_PRODUCT_CATEGORY: C.X_SERIES_DAQ,
            C.DEV_AI_MAX_SINGLE_RATE: b.ai_max_single_rate_Hz,
            C.DEV_AI_MAX_MULTI_RATE: b.ai_max_multi_rate_Hz,
            C.DEV_AO_MAX_RATE: b.ao_max_rate_Hz,
            C.DEV_AI_VOLTAGE_RNGS: [v for r in b.ai_ranges_V for v in (-r, r)],
            C.DEV_AO_VOLTAGE_RNGS: [v for r in b.ao_ranges_V for v in (-r, r)],
        }
        if _attr(req) not in table:
            raise DaqmxError(
                "ATTRIBUTE_NOT_SUPPORTED_IN_TASK_CONTEXT", f"Property: 0x{_attr(req):X}"
            )
        return table[_attr(req)]

    def GetDeviceAttributeString(self, req, ctx):
        return pb.GetDeviceAttributeStringResponse(value=str(self._device_attr(req)))

    def GetDeviceAttributeBool(self, req, ctx):
        return pb.GetDeviceAttributeBoolResponse(value=bool(self._device_attr(req)))

    def GetDeviceAttributeDouble(self, req, ctx):
        return pb.GetDeviceAttributeDoubleResponse(value=float(self._device_attr(req)))

    def GetDeviceAttributeInt32(self, req, ctx):
        return pb.GetDeviceAttributeInt32Response(value_raw=int(self._device_attr(req)))

    def GetDeviceAttributeDoubleArray(self, req, ctx):
        return pb.GetDeviceAttributeDoubleArrayResponse(value=list(self._device_attr(req)))

    def GetErrorString(self, req, ctx):
        return pb.GetErrorStringResponse(error_string=error_string(req.error_code))

    # -- tasks and channels ---------------------------------------------------------------------
    def CreateTask(self, req, ctx):
        name, new = self.device.create_task(req.session_name, req.initialization_behavior)
        return pb.CreateTaskResponse(task=Session(name=name), new_session_initialized=new)

    def ClearTask(self, req, ctx):
        self.device.clear_task(req.task.name)
        return pb.ClearTaskResponse()

    def _add(self, req, kind: str, term: int = C.TERM_DEFAULT) -> None:
        self.device.add_channels(
            req.task.name,
            kind,
            unflatten_channel_string(req.physical_channel),
            unflatten_channel_string(req.name_to_assign_to_channel),
            float(req.min_val),
            float(req.max_val),
            _enum(req, "units"),
            term,
        )

    def CreateAOVoltageChan(self, req, ctx):
        self._add(req, "ao")
        return pb.CreateAOVoltageChanResponse()

    def CreateAIVoltageChan(self, req, ctx):
        self._add(req, "ai", _enum(req, "terminal_config"))
        return pb.CreateAIVoltageChanResponse()

    # -- timing, triggers, buffers --------------------------------------------------------------
    def CfgSampClkTiming(self, req, ctx):
        timing = Timing(
            float(req.rate),
            req.source,
            _enum(req, "sample_mode"),
            int(req.samps_per_chan),
            _enum(req, "active_edge") or C.RISING,
        )
        self.device.cfg_timing(req.task.name, timing)
        return pb.CfgSampClkTimingResponse()

    def CfgDigEdgeStartTrig(self, req, ctx):
        self.device.cfg_start_trigger(req.task.name, req.trigger_source)
        return pb.CfgDigEdgeStartTrigResponse()

    def DisableStartTrig(self, req, ctx):
        self.device.cfg_start_trigger(req.task.name, None)
        return pb.DisableStartTrigResponse()

    def CfgInputBuffer(self, req, ctx):
        with self.device.lock:
            t = self.device.task(req.task.name)
            _set_buf("in_buf_user")(self.device, t, [], req.num_samps_per_chan)
        return pb.CfgInputBufferResponse()

    def CfgOutputBuffer(self, req, ctx):
        with self.device.lock:
            t = self.device.task(req.task.name)
            _set_buf("out_buf_user")(self.device, t, [], req.num_samps_per_chan)
        return pb.CfgOutputBufferResponse()

    # -- control ------------------------------------------------------------------------------
    def StartTask(self, req, ctx):
        self.device.start(req.task.name)
        return pb.StartTaskResponse()

    def StopTask(self, req, ctx):
        self.device.stop(req.task.name)
        return pb.StopTaskResponse()

    def TaskControl(self, req, ctx):
        action = _enum(req, "action")
        if action == C.TASK_START:
            self.device.start(req.task.name)
        elif action in (C.TASK_STOP, C.TASK_ABORT):
            self.device.stop(req.task.name, report=action == C.TASK_STOP)
        elif action in (C.TASK_VERIFY, C.TASK_COMMIT, C.TASK_RESERVE, C.TASK_UNRESERVE):
            self.device.task(req.task.name)
        else:
            raise DaqmxError("INVALID_ATTRIBUTE_VALUE", f"Task action: {action}")
        return pb.TaskControlResponse()

    def IsTaskDone(self, req, ctx):
        return pb.IsTaskDoneResponse(is_task_done=self.device.is_done(req.task.name))

    def WaitUntilTaskDone(self, req, ctx):
        self.device.wait_until_done(req.task.name, float(req.time_to_wait))
        return pb.WaitUntilTaskDoneResponse()

    # -- data ---------------------------------------------------------------------------------
    def WriteAnalogF64(self, req, ctx):
        d = self.device
        with d.lock:
            n_chan = max(1, len(d.task(req.task.name).channels))
        flat = np.array(req.write_array, dtype=float)
        n = int(req.num_samps_per_chan)
        if flat.size != n * n_chan:
            raise DaqmxError(
                "INVALID_ATTRIBUTE_VALUE",
                f"write_array holds {flat.size} values; num_samps_per_chan x channels = "
                f"{n} x {n_chan}",
                f"Task Name: {req.task.name}",
                samps_written=0,
            )
        if _enum(req, "data_layout") == C.GROUP_BY_SCAN_NUMBER:
            data = flat.reshape(n, n_chan).T
        else:
            data = flat.reshape(n_chan, n)
        written = d.write(req.task.name, data, bool(req.auto_start), float(req.timeout))
        return pb.WriteAnalogF64Response(samps_per_chan_written=written)

    def ReadAnalogF64(self, req, ctx):
        d = self.device
        n_req = int(req.num_samps_per_chan)
        n_chan = len(d.task(req.task.name).channels)
        if n_req > 0 and req.array_size_in_samps < n_req * n_chan:  # before samples are taken
            raise DaqmxError(
                "READ_BUFFER_TOO_SMALL",
                f"Buffer size: {req.array_size_in_samps}; samples to read: {n_req * n_chan}",
                f"Task Name: {req.task.name}",
                samps_read=0,
            )
        data, err = d.read(req.task.name, n_req, float(req.timeout))
        if err is not None:  # the real server: error status; the partial data do not travel
            raise err
        if req.array_size_in_samps < data.size:
            raise DaqmxError(
                "READ_BUFFER_TOO_SMALL",
                f"Buffer size: {req.array_size_in_samps}; samples to read: {data.size}",
                f"Task Name: {req.task.name}",
                samps_read=0,
            )
        flat = data.T.ravel() if _enum(req, "fill_mode") == C.GROUP_BY_SCAN_NUMBER else data.ravel()
        return pb.ReadAnalogF64Response(read_array=flat.tolist(), samps_per_chan_read=data.shape[1])

    # -- generic attributes ---------------------------------------------------------------------
    def _get(self, group: str, req) -> Any:
        d = self.device
        with d.lock:
            t = d.task(req.task.name)
            chans = d.select_channels(t, unflatten_channel_string(getattr(req, "channel", "")))
            key = (group, _attr(req))
            if key in GETTERS and (group != "Chan" or chans):
                return GETTERS[key](d, t, chans)
            if key[1] in t.extra:
                return t.extra[key[1]]
            raise _unsupported(group, key[1], t)

    def _set(self, group: str, req) -> None:
        d = self.device
        with d.lock:
            t = d.task(req.task.name)
            chans = d.select_channels(t, unflatten_channel_string(getattr(req, "channel", "")))
            key = (group, _attr(req))
            fields = req.DESCRIPTOR.fields_by_name
            value = _enum(req, "value") if "value_raw" in fields else req.value
            if key in SETTERS:
                SETTERS[key](d, t, chans, value)
            elif key in _STORED:
                t.extra[key[1]] = value
            else:
                raise _unsupported(group, key[1], t)


def _getter(group: str, typ: str, resp_cls) -> Callable:
    int32 = "value_raw" in resp_cls.DESCRIPTOR.fields_by_name
    cast = {"Bool": bool, "Double": float, "String": str}.get(typ, int)

    def rpc(self, req, ctx):
        value = cast(self._get(group, req))
        return resp_cls(value_raw=value) if int32 else resp_cls(value=value)

    return rpc


def _setter(group: str, resp_cls) -> Callable:
    def rpc(self, req, ctx):
        self._set(group, req)
        return resp_cls()

    return rpc


for _g in _GROUPS:
    for _t in _TYPES:
        for _verb in ("Get", "Set"):
            _name = f"{_verb}{_g}Attribute{_t}"
            _resp = getattr(pb, f"{_name}Response", None)
            if _resp is not None:
                setattr(
                    SimDaqServicer,
                    _name,
                    _getter(_g, _t, _resp) if _verb == "Get" else _setter(_g, _resp),
                )

#: every RPC of the service, from the descriptor of NI's nidaqmx.proto
ALL_RPCS: tuple[str, ...] = tuple(m.name for m in pb.DESCRIPTOR.services_by_name["NiDAQmx"].methods)
#: the RPCs the simulated device answers (the rest answer UNIMPLEMENTED)
IMPLEMENTED: tuple[str, ...] = tuple(n for n in ALL_RPCS if n in SimDaqServicer.__dict__)


for _name in ALL_RPCS:
    _fn = SimDaqServicer.__dict__.get(_name)
    setattr(SimDaqServicer, _name, handler(_name, _fn) if _fn else unimplemented(_name))
