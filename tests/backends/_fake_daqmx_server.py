# ruff: noqa  (temporary stand-in copied from the research prototype; replaced by nbvs sim-daq at merge)
"""TEMPORARY STAND-IN for `nbvs sim-daq` (issue 13): the research fake NI-DAQmx gRPC server.

Copied from /work/daqresearch/fake_server.py for the daq_rig / nidaqmx_io tests until the
sim-daq helper's `nbvs sim-daq` lands; the lead replaces it at merge.  Changes from the
research copy: ``--latency-samples N`` (the loopback channel LOOPBACK_AI = ai1 reads ao0
delayed by N samples; ai0 stays GAIN * ao0 + OFFSET, undelayed) and the bound port printed as
``fake-daq: listening on 127.0.0.1:P`` (``--port 0`` picks a free one).

Minimal fake NI-DAQmx gRPC device server (research prototype).

Speaks the `nidaqmx_grpc.NiDAQmx` service from the real `nidaqmx` 1.7.0 package's
generated stubs, well enough for the real `nidaqmx` Python library (gRPC interpreter)
to create an AO and an AI voltage task on a simulated "Dev1", configure sample-clock
timing (AI slaved to /Dev1/ao/SampleClock and/or /Dev1/ao/StartTrigger), disable
regeneration, set buffer sizes, write/read float64, start/stop/wait/clear, and query
the stream counters.

Signal model: ao0 is wired to ai0 through a gain stage: AI(t) = GAIN * AO(t) + OFFSET.
Time is wall-clock time: a running task has produced floor((now - t0) * rate) samples.

Errors travel like the real NI gRPC Device Server: gRPC status UNKNOWN, details = the
error text, trailing metadata ('ni-error', '<code>') and, for reads/writes,
('ni-samps-per-chan-read'|'ni-samps-per-chan-written', '<n>').

Every RPC is logged (name + one-line request, arrays abbreviated) to stderr or --log.

Run:  venv/bin/python fake_server.py --port 50051 [--log rpc.log]
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
import threading
import time
from concurrent import futures

import grpc
import numpy as np
from google.protobuf import text_format

from nidaqmx._stubs import nidaqmx_pb2 as pb
from nidaqmx._stubs import nidaqmx_pb2_grpc as pb_grpc
import session_pb2
from nidaqmx.utils import flatten_channel_string, unflatten_channel_string

log = logging.getLogger("fakedaq")

GAIN, OFFSET = 0.5, 0.25  # AI = GAIN*AO + OFFSET (ao0 -> ai0 loopback)
LOOPBACK_AI = "ai1"  # reads AO delayed by LATENCY_SAMPLES (stand-in addition)
LATENCY_SAMPLES = 0

# ---- DAQmx constants (values as in nidaqmx.constants / NIDAQmx.h) ----
FINITE, CONTINUOUS = 10178, 10123
ALLOW_REGEN, DONT_ALLOW_REGEN = 10097, 10158
CHAN_AI, CHAN_AO = 10100, 10102
USAGE_VOLTAGE = 10322  # AI meas type / AO output type: voltage
VOLTS = 10348
TERM_DEFAULT, TERM_RSE, TERM_NRSE, TERM_DIFF, TERM_PSEUDODIFF = -1, 10083, 10078, 10106, 12529
RISING = 10280
GROUP_BY_CHANNEL, GROUP_BY_SCAN = 0, 1
TASK_ABORT, TASK_COMMIT, TASK_RESERVE, TASK_START, TASK_STOP, TASK_UNRESERVE, TASK_VERIFY = (
    6,
    3,
    4,
    0,
    1,
    5,
    2,
)

# ---- DAQmx error codes ----
E_INVALID_ATTR_VALUE = -200077
E_INVALID_TASK = -200088
E_DEVICE_NOT_FOUND = -200220  # DAQmxErrorInvalidDeviceID
E_PHYS_CHAN_NOT_EXIST = -200170
E_SAMPLES_NO_LONGER_AVAILABLE = -200279  # AI buffer overflow (overwritten)
E_SAMPLES_NOT_YET_AVAILABLE = -200284  # read timeout
E_SAMPLES_WILL_NEVER_BE_AVAILABLE = -200278
E_REGEN_UNDERFLOW = -200290  # GenStoppedToPreventRegenOfOldSamples
E_WAIT_UNTIL_DONE_TIMEOUT = -200560
E_NO_MORE_SPACE = -200293
E_ATTR_NOT_SUPPORTED = -200452  # SpecifiedAttrNotValid (generic "not supported")
E_INVALID_TIMING_SOURCE = -89120  # route not valid / source terminal invalid
E_READ_NO_INPUT = -200475
E_WRITE_NO_OUTPUT = -200477

ERROR_TEXT = {
    E_INVALID_ATTR_VALUE: "Requested value is not a supported value for this property. The property value may be invalid because it conflicts with another property.",
    E_INVALID_TASK: "Task specified is invalid or does not exist.",
    E_DEVICE_NOT_FOUND: "Device identifier is invalid.",
    E_PHYS_CHAN_NOT_EXIST: "Physical channel specified does not exist on this device.",
    E_SAMPLES_NO_LONGER_AVAILABLE: "The application is not able to keep up with the hardware acquisition. Attempted to read samples that are no longer available.",
    E_SAMPLES_NOT_YET_AVAILABLE: "Some or all of the samples requested have not yet been acquired.",
    E_SAMPLES_WILL_NEVER_BE_AVAILABLE: "Attempted to read samples beyond the final sample acquired.",
    E_REGEN_UNDERFLOW: "The generation has stopped to prevent the regeneration of old samples. Your application was unable to write samples to the background buffer fast enough to prevent old samples from being regenerated.",
    E_WAIT_UNTIL_DONE_TIMEOUT: "Wait Until Done did not indicate that the task was done within the specified timeout.",
    E_NO_MORE_SPACE: "Attempted to write samples when there is no more space in the buffer.",
    E_ATTR_NOT_SUPPORTED: "Specified property is not supported by the device or is not applicable to the task.",
    E_INVALID_TIMING_SOURCE: "Source terminal to be routed could not be found on the device.",
}


class DaqFault(Exception):
    def __init__(self, code, msg=None, samps_read=None, samps_written=None):
        super().__init__(msg or ERROR_TEXT.get(code, f"DAQmx error {code}"))
        self.code, self.samps_read, self.samps_written = code, samps_read, samps_written


# ---- simulated device ----
DEVICES = {
    "Dev1": {
        "product_type": "PCIe-6363 (simulated)",
        "ao": [f"ao{i}" for i in range(4)],
        "ai": [f"ai{i}" for i in range(16)],
        "ao_range": (-10.0, 10.0),
        "ai_range": (-10.0, 10.0),
        "max_ao_rate": 2.86e6,
        "max_ai_rate": 2.0e6,
        "ao_buf_default": 8191,  # onboard FIFO-ish default when no timing
    }
}


class Chan:
    def __init__(self, kind, dev, phys_short, name, vmin, vmax, term=TERM_DEFAULT):
        self.kind, self.dev, self.phys_short = kind, dev, phys_short
        self.phys = f"{dev}/{phys_short}"
        self.name = name or self.phys
        self.vmin, self.vmax, self.term = vmin, vmax, term


class TaskState:
    def __init__(self, name):
        self.name = name
        self.chans: list[Chan] = []
        self.timing_configured = False
        self.rate = 1000.0
        self.clk_source = ""
        self.samp_mode = FINITE
        self.samps_per_chan = 1000
        self.start_trig_src = None  # None => no trigger
        self.regen = ALLOW_REGEN
        self.out_buf = None  # None => auto
        self.in_buf = None
        self.running = False
        self.armed = False  # started but waiting for master clock/trigger
        self.t0 = None  # time of first sample clock
        self.stop_time = None
        self.ao_buf = np.zeros((0, 0))  # (nchan, nsamp) written samples
        self.write_pos = 0  # where the next write goes (samples/chan) relative to stream start
        self.read_pos = 0  # AI: total samples/chan read so far
        self.read_all_avail = False
        self.relative_to = None
        self.offset = 0
        self.attrs = {}  # generic attribute store (attr id -> value)

    # ---- derived ----
    @property
    def kind(self):
        return self.chans[0].kind if self.chans else None

    @property
    def dev(self):
        return self.chans[0].dev if self.chans else "Dev1"

    def effective_out_buf(self):
        if self.out_buf is not None:
            return self.out_buf
        return max(self.write_pos, 1)  # DAQmx sizes the buffer from the first write

    def effective_in_buf(self):
        if self.in_buf is not None:
            return self.in_buf
        if not self.timing_configured:
            return 0
        if self.samp_mode == FINITE:
            return self.samps_per_chan
        # DAQmx defaults for continuous: by rate
        r = self.rate
        return 1000 if r <= 100 else 10000 if r <= 10000 else 100000 if r <= 1e6 else 1000000

    def clock_count(self, now=None):
        """Number of sample clock ticks since t0 (raw, unbounded)."""
        if self.t0 is None:
            return 0
        end = self.stop_time if self.stop_time is not None else (now or time.monotonic())
        return max(0, int(math.floor((end - self.t0) * self.rate + 1e-9)))


class Sim:
    def __init__(self):
        self.lock = threading.RLock()
        self.tasks: dict[str, TaskState] = {}
        self.unnamed = 0

    # -- AO model --
    def ao_generated(self, t: TaskState, now=None):
        """AO samples/chan generated so far, and fault code if an underflow happened."""
        if t.t0 is None:
            return 0, None
        n = t.clock_count(now)
        if t.samp_mode == FINITE:
            limit = t.samps_per_chan
            if n >= limit and t.write_pos >= limit:
                return limit, None
        if t.regen == DONT_ALLOW_REGEN:
            if n > t.write_pos:
                return t.write_pos, E_REGEN_UNDERFLOW
            return n, None
        # regeneration allowed: generation loops over the buffer
        if t.samp_mode == FINITE:
            return min(n, t.samps_per_chan), None
        return n, None

    def ao_values_at(self, ao: TaskState, chan_idx: int, when: np.ndarray) -> np.ndarray:
        """AO output voltage of channel `chan_idx` at the (monotonic) times `when` (vectorised)."""
        out = np.zeros(when.shape)
        if ao is None or ao.t0 is None or ao.ao_buf.size == 0:
            return out
        buf = ao.ao_buf
        k = np.floor((when - ao.t0) * ao.rate + 1e-6).astype(
            np.int64
        )  # AO sample index on the shared clock
        if ao.samp_mode == FINITE:
            k = np.minimum(
                k, ao.samps_per_chan - 1
            )  # after a finite generation the output holds the last value
        if ao.regen == ALLOW_REGEN:
            k = np.where(k >= 0, k % buf.shape[1], k)
        else:
            k = np.minimum(k, buf.shape[1] - 1)  # underflow: output holds the last written value
        ci = min(chan_idx, buf.shape[0] - 1)
        valid = k >= 0
        out[valid] = buf[ci, k[valid]]
        return out

    def find_ao_master(self, dev):
        for t in self.tasks.values():
            if t.kind == "AO" and t.dev == dev and (t.running or t.armed):
                return t
        return None


def _short(msg) -> str:
    s = text_format.MessageToString(msg, as_one_line=True)
    if len(s) > 300:
        s = s[:300] + " ..."
    return s


def _task_name(req) -> str:
    return req.task.name


def _norm_term(s: str) -> str:
    return s.strip().lower().lstrip("/")


class FakeNiDAQmx(pb_grpc.NiDAQmxServicer):
    def __init__(self):
        self.sim = Sim()

    # ---------- helpers ----------
    def _task(self, req) -> TaskState:
        t = self.sim.tasks.get(_task_name(req))
        if t is None:
            raise DaqFault(E_INVALID_TASK)
        return t

    def _parse_phys(self, spec: str, kind: str):
        out = []
        for part in [p.strip() for p in spec.split(",") if p.strip()]:
            if "/" not in part:
                raise DaqFault(
                    E_PHYS_CHAN_NOT_EXIST,
                    f"Physical channel specified does not exist on this device.\nPhysical Channel Name: {part}",
                )
            dev, ch = part.split("/", 1)
            if dev not in DEVICES:
                raise DaqFault(
                    E_DEVICE_NOT_FOUND, f"Device identifier is invalid.\nDevice Specified: {dev}"
                )
            names = DEVICES[dev][kind.lower()]
            if ":" in ch:  # range like ao0:1
                a, b = ch.split(":")
                prefix = a.rstrip("0123456789")
                ia, ib = int(a[len(prefix) :]), int(b.lstrip(prefix) if not b.isdigit() else b)
                chs = [f"{prefix}{i}" for i in range(ia, ib + 1)]
            else:
                chs = [ch]
            for c in chs:
                if c not in names:
                    raise DaqFault(
                        E_PHYS_CHAN_NOT_EXIST,
                        f"Physical channel specified does not exist on this device.\nPhysical Channel Name: {c}\nDevice: {dev}",
                    )
                out.append((dev, c))
        return out

    def _add_chans(self, t, kind, req, term=TERM_DEFAULT):
        if t.running:
            raise DaqFault(
                -200479, "Specified operation cannot be performed while the task is running."
            )
        rng = DEVICES["Dev1"]["ao_range" if kind == "AO" else "ai_range"]
        if not (rng[0] <= req.min_val < req.max_val <= rng[1]):
            which = "Maximum Value" if req.max_val > rng[1] else "Minimum Value"
            raise DaqFault(
                E_INVALID_ATTR_VALUE,
                f"{ERROR_TEXT[E_INVALID_ATTR_VALUE]}\nProperty: {'AO' if kind == 'AO' else 'AI'}.{which}\n"
                f"Requested Value: {req.max_val if which.startswith('Max') else req.min_val}\n"
                f"Possible Values: {rng[0]} to {rng[1]}",
            )
        if t.chans and t.kind != kind:
            raise DaqFault(
                -200559,
                "Task cannot contain a channel of the specified type because it already contains channels of a different type.",
            )
        phys = self._parse_phys(req.physical_channel, kind)
        names = [n.strip() for n in req.name_to_assign_to_channel.split(",") if n.strip()]
        for i, (dev, c) in enumerate(phys):
            nm = names[i] if i < len(names) else (f"{names[0]}{i}" if names else "")
            t.chans.append(Chan(kind, dev, c, nm, req.min_val, req.max_val, term))

    def _chan_list(self, t, channel: str):
        if not channel:
            return t.chans
        # the library sends flattened lists, e.g. "Dev1/ai0:3" for 4 channels -> expand ranges
        wanted = unflatten_channel_string(channel)
        out = [c for c in t.chans if c.name in wanted or c.phys in wanted]
        if not out:
            raise DaqFault(
                -200486, f"Specified channel is not in the task.\nChannel Name: {channel}"
            )
        return out

    # ---------- system / driver ----------
    def GetSystemInfoAttributeUInt32(self, req, ctx):
        vals = {0x1272: 25, 0x1923: 5, 0x2F22: 0}  # driver version 25.5.0
        if req.attribute_raw not in vals:
            raise DaqFault(E_ATTR_NOT_SUPPORTED)
        return pb.GetSystemInfoAttributeUInt32Response(value=vals[req.attribute_raw])

    def GetSystemInfoAttributeString(self, req, ctx):
        if req.attribute_raw == 0x193B:  # DevNames
            return pb.GetSystemInfoAttributeStringResponse(value=", ".join(DEVICES))
        if req.attribute_raw == 0x1265:  # Tasks
            return pb.GetSystemInfoAttributeStringResponse(value=", ".join(self.sim.tasks))
        raise DaqFault(E_ATTR_NOT_SUPPORTED)

    def GetErrorString(self, req, ctx):
        return pb.GetErrorStringResponse(error_string=ERROR_TEXT.get(req.error_code, ""))

    def GetExtendedErrorInfo(self, req, ctx):
        return pb.GetExtendedErrorInfoResponse(error_string="")

    # ---------- task lifecycle ----------
    def CreateTask(self, req, ctx):
        with self.sim.lock:
            name = req.session_name
            if not name:
                name = f"_unnamedTask<{self.sim.unnamed}>"
                self.sim.unnamed += 1
            if name in self.sim.tasks:
                if req.initialization_behavior == 1:  # INITIALIZE_SERVER_SESSION
                    raise DaqFault(
                        -200089,
                        f"Task name specified conflicts with an existing task name.\nTask Name: {name}",
                    )
                return pb.CreateTaskResponse(
                    task=session_pb2.Session(name=name), new_session_initialized=False
                )
            if req.initialization_behavior == 2:  # ATTACH_TO_SERVER_SESSION
                raise DaqFault(E_INVALID_TASK)
            self.sim.tasks[name] = TaskState(name)
            return pb.CreateTaskResponse(
                task=session_pb2.Session(name=name), new_session_initialized=True
            )

    def ClearTask(self, req, ctx):
        with self.sim.lock:
            if self.sim.tasks.pop(_task_name(req), None) is None:
                raise DaqFault(E_INVALID_TASK)
        return pb.ClearTaskResponse()

    def CreateAOVoltageChan(self, req, ctx):
        with self.sim.lock:
            self._add_chans(self._task(req), "AO", req)
        return pb.CreateAOVoltageChanResponse()

    def CreateAIVoltageChan(self, req, ctx):
        with self.sim.lock:
            self._add_chans(self._task(req), "AI", req, term=req.terminal_config_raw)
        return pb.CreateAIVoltageChanResponse()

    def CfgSampClkTiming(self, req, ctx):
        with self.sim.lock:
            t = self._task(req)
            dev = DEVICES[t.dev]
            maxr = dev["max_ao_rate"] if t.kind == "AO" else dev["max_ai_rate"]
            if not (0 < req.rate <= maxr):
                raise DaqFault(
                    E_INVALID_ATTR_VALUE,
                    f"{ERROR_TEXT[E_INVALID_ATTR_VALUE]}\nProperty: SampClk.Rate\nRequested Value: {req.rate}\nPossible Values: 0 to {maxr}",
                )
            src = _norm_term(req.source)
            if src and src not in ("dev1/ao/sampleclock", "dev1/ai/sampleclock", "onboardclock"):
                raise DaqFault(
                    E_INVALID_TIMING_SOURCE,
                    f"{ERROR_TEXT[E_INVALID_TIMING_SOURCE]}\nSource Terminal: {req.source}",
                )
            t.timing_configured = True
            t.rate, t.clk_source = req.rate, req.source
            t.samp_mode, t.samps_per_chan = req.sample_mode_raw, req.samps_per_chan
        return pb.CfgSampClkTimingResponse()

    def CfgDigEdgeStartTrig(self, req, ctx):
        with self.sim.lock:
            t = self._task(req)
            src = _norm_term(req.trigger_source)
            if src not in (
                "dev1/ao/starttrigger",
                "dev1/ai/starttrigger",
                "dev1/pfi0",
                "dev1/pfi1",
            ):
                raise DaqFault(
                    E_INVALID_TIMING_SOURCE,
                    f"{ERROR_TEXT[E_INVALID_TIMING_SOURCE]}\nSource Terminal: {req.trigger_source}",
                )
            t.start_trig_src = req.trigger_source
        return pb.CfgDigEdgeStartTrigResponse()

    def DisableStartTrig(self, req, ctx):
        with self.sim.lock:
            self._task(req).start_trig_src = None
        return pb.DisableStartTrigResponse()

    def _slaved_to_ao(self, t: TaskState):
        return t.kind == "AI" and (
            "ao/sampleclock" in _norm_term(t.clk_source)
            or (t.start_trig_src is not None and "ao/starttrigger" in _norm_term(t.start_trig_src))
        )

    def _start(self, t: TaskState):
        if t.running or t.armed:
            return
        if not t.chans:
            raise DaqFault(
                -200478,
                "Specified operation cannot be performed when there are no channels in the task.",
            )
        now = time.monotonic()
        t.stop_time = None
        if t.kind == "AO":
            if t.timing_configured and t.write_pos == 0:
                raise DaqFault(
                    -200462, "Generation cannot be started, because the output buffer is empty."
                )
            t.running, t.t0 = True, now
            # release AI tasks that wait on this AO task's clock/trigger
            for o in self.sim.tasks.values():
                if o.armed and o.dev == t.dev:
                    o.armed, o.running, o.t0 = False, True, now
        else:
            t.read_pos = 0
            master = self.sim.find_ao_master(t.dev) if self._slaved_to_ao(t) else None
            if self._slaved_to_ao(t) and (master is None or master.t0 is None):
                t.armed, t.t0 = True, None  # wait for AO start
            else:
                t.running, t.t0 = True, (master.t0 if master else now)

    def StartTask(self, req, ctx):
        with self.sim.lock:
            self._start(self._task(req))
        return pb.StartTaskResponse()

    def _stop(self, t: TaskState):
        if t.running and t.t0 is not None:
            t.stop_time = time.monotonic()
            if t.kind == "AO":
                # freeze: generated count stays queryable after stop
                t.attrs["_generated_at_stop"] = self.sim.ao_generated(t)[0]
        t.running = t.armed = False

    def StopTask(self, req, ctx):
        with self.sim.lock:
            t = self._task(req)
            err = None
            if t.kind == "AO" and t.running:
                _, err = self.sim.ao_generated(t)
            self._stop(t)
            if t.kind == "AO":
                t.write_pos = 0
                t.ao_buf = np.zeros((len(t.chans), 0))
            if err:
                raise DaqFault(err)
        return pb.StopTaskResponse()

    def TaskControl(self, req, ctx):
        with self.sim.lock:
            t = self._task(req)
            a = req.action_raw
            if a == TASK_START:
                self._start(t)
            elif a in (TASK_STOP, TASK_ABORT):
                self._stop(t)
        return pb.TaskControlResponse()

    def _is_done(self, t: TaskState):
        """Returns (done, error)."""
        if not t.timing_configured:
            return True, None
        if t.armed:
            return False, None
        if not t.running:
            return True, None
        if t.kind == "AO":
            gen, err = self.sim.ao_generated(t)
            if err:
                return True, err
            return (t.samp_mode == FINITE and gen >= t.samps_per_chan), None
        if t.samp_mode == FINITE:
            return t.clock_count() >= t.samps_per_chan, None
        return False, None

    def IsTaskDone(self, req, ctx):
        with self.sim.lock:
            done, err = self._is_done(self._task(req))
        if err:
            raise DaqFault(err)
        return pb.IsTaskDoneResponse(is_task_done=done)

    def WaitUntilTaskDone(self, req, ctx):
        deadline = None if req.time_to_wait < 0 else time.monotonic() + req.time_to_wait
        while True:
            with self.sim.lock:
                t = self._task(req)
                done, err = self._is_done(t)
                if err:
                    self._stop(t)
                    raise DaqFault(err)
                if done:
                    return pb.WaitUntilTaskDoneResponse()
            if deadline is not None and time.monotonic() >= deadline:
                raise DaqFault(E_WAIT_UNTIL_DONE_TIMEOUT)
            time.sleep(0.002)

    # ---------- write / read ----------
    def WriteAnalogF64(self, req, ctx):
        with self.sim.lock:
            t = self._task(req)
            if t.kind != "AO":
                raise DaqFault(
                    E_WRITE_NO_OUTPUT,
                    "Write cannot be performed, because there are no output channels in this task.",
                )
            nch, n = len(t.chans), req.num_samps_per_chan
            data = np.asarray(req.write_array, dtype=np.float64)
            if data.size != nch * n:
                raise DaqFault(
                    -200103, "Number of samples to write must be the same for every channel."
                )
            data = (
                data.reshape((nch, n))
                if req.data_layout_raw == GROUP_BY_CHANNEL
                else data.reshape((n, nch)).T
            )
            for i, c in enumerate(t.chans):
                if data.size and (data[i].max() > c.vmax + 1e-9 or data[i].min() < c.vmin - 1e-9):
                    raise DaqFault(
                        -200561,
                        f"Attempted writing analog data that is too large or too small.\nChannel Name: {c.name}",
                        samps_written=0,
                    )
            if t.running and t.kind == "AO":
                gen, err = self.sim.ao_generated(t)
                if err:
                    raise DaqFault(err, samps_written=0)
                if t.regen == DONT_ALLOW_REGEN and t.write_pos + n - gen > t.effective_out_buf():
                    raise DaqFault(
                        E_NO_MORE_SPACE, samps_written=0
                    )  # (real DAQmx would block up to timeout)
            if not t.timing_configured:
                t.ao_buf = data[:, -1:]  # on-demand: just the current value
                t.write_pos = 1
            else:
                if (
                    t.out_buf is not None
                    and not t.running
                    and t.write_pos + n > t.out_buf
                    and t.regen == ALLOW_REGEN
                ):
                    raise DaqFault(E_NO_MORE_SPACE, samps_written=0)
                t.ao_buf = (
                    np.concatenate([t.ao_buf.reshape((nch, -1)), data], axis=1)
                    if t.write_pos
                    else data.copy()
                )
                t.write_pos += n
            if req.auto_start and not t.running and not t.armed:
                self._start(t)
        return pb.WriteAnalogF64Response(samps_per_chan_written=n)

    def ReadAnalogF64(self, req, ctx):
        n_req = req.num_samps_per_chan
        deadline = None if req.timeout < 0 else time.monotonic() + req.timeout
        while True:
            with self.sim.lock:
                t = self._task(req)
                if t.kind != "AI":
                    raise DaqFault(
                        E_READ_NO_INPUT,
                        "Read cannot be performed, because there are no input channels in this task.",
                    )
                if not t.running and not t.armed and t.stop_time is None and t.timing_configured:
                    self._start(t)  # DAQmx auto-starts a task on read
                nch = len(t.chans)
                if not t.timing_configured:  # on-demand single point
                    t.t0 = time.monotonic() if t.t0 is None else t.t0
                    n = max(n_req, 1)
                    acquired = t.read_pos + n
                else:
                    acquired = t.clock_count() if t.t0 is not None else 0
                    if t.samp_mode == FINITE:
                        acquired = min(acquired, t.samps_per_chan)
                        n = t.samps_per_chan - t.read_pos if n_req == -1 else n_req
                        if t.read_pos + n > t.samps_per_chan:
                            raise DaqFault(E_SAMPLES_WILL_NEVER_BE_AVAILABLE, samps_read=0)
                    else:
                        n = acquired - t.read_pos if n_req == -1 else n_req
                        bufsz = t.effective_in_buf()
                        if acquired - t.read_pos > bufsz:
                            raise DaqFault(E_SAMPLES_NO_LONGER_AVAILABLE, samps_read=0)
                avail = acquired - t.read_pos
                if avail >= n or (deadline is not None and time.monotonic() >= deadline):
                    got = min(avail, n)
                    if req.array_size_in_samps < got * nch:
                        raise DaqFault(
                            -200229, "Buffer is too small to fit read data.", samps_read=0
                        )
                    master = self.sim.find_ao_master(t.dev) or self._last_ao(t.dev)
                    data = np.empty((nch, got))
                    when = (t.t0 if t.t0 is not None else 0.0) + (
                        t.read_pos + np.arange(got)
                    ) / t.rate
                    for ci, c in enumerate(t.chans):
                        ao_idx = (
                            int(c.phys_short[2:]) if c.phys_short[2:].isdigit() else 0
                        )  # aiN <- aoN
                        delay = LATENCY_SAMPLES / t.rate if c.phys_short == LOOPBACK_AI else 0.0
                        v = GAIN * self.sim.ao_values_at(master, ao_idx, when - delay) + OFFSET
                        data[ci] = np.clip(v, c.vmin, c.vmax)
                    t.read_pos += got
                    flat = (
                        data.reshape(-1)
                        if req.fill_mode_raw == GROUP_BY_CHANNEL
                        else data.T.reshape(-1)
                    )
                    if got < n:
                        # Real server: error status + ni-samps-per-chan-read trailer; data is NOT returned.
                        raise DaqFault(E_SAMPLES_NOT_YET_AVAILABLE, samps_read=got)
                    return pb.ReadAnalogF64Response(
                        read_array=flat.tolist(), samps_per_chan_read=got
                    )
            time.sleep(0.002)

    def _last_ao(self, dev):
        for t in self.sim.tasks.values():
            if t.kind == "AO" and t.dev == dev and t.t0 is not None:
                return t
        return None

    # ---------- attributes ----------
    def _attr(self, kind, req):
        """Central attribute getter: returns python value for (kind, attribute id)."""
        a = req.attribute_raw
        t = self._task(req)
        if kind == "task":
            if a == 0x1276:  # Task.Name
                return t.name
            if a == 0x1273:  # Task.Channels
                return flatten_channel_string([c.name for c in t.chans])
            if a == 0x2181:  # Task.NumChans
                return len(t.chans)
            if a == 0x230E:  # Task.Devices
                return ", ".join(dict.fromkeys(c.dev for c in t.chans))
            if a == 0x29BA:  # Task.NumDevices
                return len(set(c.dev for c in t.chans))
            if a == 0x1214:  # Task.Complete
                return self._is_done(t)[0]
        if kind == "chan":
            cl = self._chan_list(t, req.channel)
            c = cl[0]
            if a == 0x187F:  # ChanType
                return CHAN_AI if c.kind == "AI" else CHAN_AO
            if a == 0x18F5:  # PhysicalChanName
                return ", ".join(x.phys for x in cl)
            if a == 0x0695:  # AI.MeasType
                return USAGE_VOLTAGE
            if a == 0x1108:  # AO.OutputType
                return USAGE_VOLTAGE
            if a in (0x17DD, 0x1186):  # AI.Max / AO.Max
                return c.vmax
            if a in (0x17DE, 0x1187):  # AI.Min / AO.Min
                return c.vmin
            if a == 0x1097:  # AI.TermCfg
                return TERM_DIFF if c.term in (TERM_DEFAULT,) else c.term
            if a in (0x1094, 0x1184):  # AI.Voltage.Units / AO.Voltage.Units
                return VOLTS
        if kind == "timing":
            if a == 0x1344:  # SampClk.Rate
                return t.rate
            if a == 0x1852:  # SampClk.Src
                return t.clk_source or f"/{t.dev}/{'ao' if t.kind == 'AO' else 'ai'}/SampleClock"
            if a == 0x1300:  # SampQuant.SampMode
                return t.samp_mode
            if a == 0x1310:  # SampQuant.SampPerChan
                return t.samps_per_chan
            if a == 0x1347:  # SampTimingType
                return 10388 if t.timing_configured else 10390  # SampleClock / OnDemand
        if kind == "trig":
            if a == 0x1393:  # StartTrig.Type
                return 10150 if t.start_trig_src else 10230  # DigEdge / None
            if a == 0x1407:  # DigEdge.StartTrig.Src
                return t.start_trig_src or ""
            if a == 0x1404:  # DigEdge.StartTrig.Edge
                return RISING
        if kind == "write":
            if a == 0x1453:  # Write.RegenMode (int32 enum)
                return t.regen
            if a == 0x192B:  # Write.TotalSampPerChanGenerated (uint64)
                if t.stop_time is not None and "_generated_at_stop" in t.attrs:
                    return t.attrs["_generated_at_stop"]
                gen, err = self.sim.ao_generated(t)
                if err:
                    raise DaqFault(err)
                return gen
            if a == 0x1460:  # Write.SpaceAvail (uint32)
                gen, _ = self.sim.ao_generated(t)
                return max(0, t.effective_out_buf() - (t.write_pos - gen))
            if a == 0x1458:  # Write.CurrWritePos (uint64)
                return t.write_pos
            if a == 0x217E:  # Write.NumChans (uint32)
                return len(t.chans)
        if kind == "read":
            if a == 0x1823:  # Read.ChannelsToRead (string)
                return flatten_channel_string([c.name for c in t.chans])
            if a == 0x1223:  # Read.AvailSampPerChan (uint32)
                if t.t0 is None:
                    return 0
                acq = t.clock_count()
                if t.samp_mode == FINITE:
                    acq = min(acq, t.samps_per_chan)
                elif acq - t.read_pos > t.effective_in_buf():
                    raise DaqFault(E_SAMPLES_NO_LONGER_AVAILABLE)
                return max(0, acq - t.read_pos)
            if a == 0x192A:  # Read.TotalSampPerChanAcquired (uint64)
                acq = t.clock_count()
                return min(acq, t.samps_per_chan) if t.samp_mode == FINITE else acq
            if a == 0x1221:  # Read.CurrReadPos (uint64)
                return t.read_pos
            if a == 0x1215:  # Read.ReadAllAvailSamp (bool)
                return t.read_all_avail
            if a == 0x217B:  # Read.NumChans (uint32)
                return len(t.chans)
            if (
                a == 0x31E8
            ):  # Read.DefaultNumberOfSamplesToRead (used for READ_ALL_AVAILABLE, driver >= 24.5)
                if t.samp_mode == FINITE and not t.read_all_avail:
                    return t.samps_per_chan - t.read_pos
                acq = t.clock_count() if t.t0 is not None else 0
                return max(0, acq - t.read_pos)
        if kind == "buffer":
            if a == 0x186D:  # Buf.Output.BufSize (uint32)
                return t.effective_out_buf()
            if a == 0x186C:  # Buf.Input.BufSize (uint32)
                return t.effective_in_buf()
        if a in t.attrs:
            return t.attrs[a]
        raise DaqFault(
            E_ATTR_NOT_SUPPORTED, f"{ERROR_TEXT[E_ATTR_NOT_SUPPORTED]}\nProperty: 0x{a:X}"
        )

    def _set_attr(self, kind, req):
        a, t = req.attribute_raw, self._task(req)
        v = _set_value(req)
        if kind == "write" and a == 0x1453:  # Write.RegenMode
            if v not in (ALLOW_REGEN, DONT_ALLOW_REGEN):
                raise DaqFault(E_INVALID_ATTR_VALUE)
            t.regen = v
            return
        if kind == "buffer" and a == 0x186C:  # Buf.Input.BufSize
            t.in_buf = int(v)
            return
        if kind == "buffer" and a == 0x186D:  # Buf.Output.BufSize
            t.out_buf = int(v)
            return
        if kind == "read" and a == 0x1215:
            t.read_all_avail = bool(v)
            return
        if kind == "timing" and a == 0x1344:
            t.rate = float(v)
            return
        if kind == "timing" and a == 0x1852:
            t.clk_source = str(v)
            return
        if kind == "timing" and a == 0x1300:
            t.samp_mode = int(v)
            return
        if kind == "timing" and a == 0x1310:
            t.samps_per_chan = int(v)
            return
        t.attrs[a] = v

    def CfgInputBuffer(self, req, ctx):
        with self.sim.lock:
            self._task(req).in_buf = req.num_samps_per_chan
        return pb.CfgInputBufferResponse()

    def CfgOutputBuffer(self, req, ctx):
        with self.sim.lock:
            self._task(req).out_buf = req.num_samps_per_chan
        return pb.CfgOutputBufferResponse()


# ---- wire up the generic attribute RPCs: Get/Set<Kind>Attribute<Type> ----
_KINDS = {
    "Task": "task",
    "Chan": "chan",
    "Timing": "timing",
    "Trig": "trig",
    "Write": "write",
    "Read": "read",
    "Buffer": "buffer",
}
_TYPES = ["Bool", "Double", "Int32", "String", "UInt32", "UInt64", "DoubleArray", "Int32Array"]


def _make_getter(kind, typ, resp_cls):
    def getter(self, req, ctx):
        with self.sim.lock:
            v = self._attr(kind, req)
        if typ == "Int32":
            return resp_cls(value_raw=int(v))  # the library reads `value_raw` for enum int32 attrs
        if typ == "Bool":
            return resp_cls(value=bool(v))
        if typ in ("UInt32", "UInt64"):
            return resp_cls(value=int(v))
        if typ == "Double":
            return resp_cls(value=float(v))
        if typ == "String":
            return resp_cls(value=str(v))
        return resp_cls(value=list(v))

    return getter


def _make_setter(kind, resp_cls):
    def setter(self, req, ctx):
        with self.sim.lock:
            self._set_attr(kind, req)
        return resp_cls()

    return setter


for _k, _kind in _KINDS.items():
    for _t in _TYPES:
        for _verb in ("Get", "Set"):
            _name = f"{_verb}{_k}Attribute{_t}"
            _resp = getattr(pb, _name + "Response", None)
            if _resp is None or _name in FakeNiDAQmx.__dict__:
                continue
            setattr(
                FakeNiDAQmx,
                _name,
                _make_getter(_kind, _t, _resp) if _verb == "Get" else _make_setter(_kind, _resp),
            )


def _set_value(req):
    """Value of a Set*Attribute* request; int32 enum setters carry it in the `value_enum` oneof."""
    if "value_raw" in req.DESCRIPTOR.fields_by_name:
        return req.value_raw if req.WhichOneof("value_enum") == "value_raw" else int(req.value)
    return req.value


# ---- logging + error translation wrapper around every servicer method ----
def _wrap(name, fn, implemented):
    def handler(self, req, ctx):
        log.info("RPC %s%s %s", name, "" if implemented else " [UNIMPLEMENTED]", _short(req))
        if not implemented:
            ctx.abort(grpc.StatusCode.UNIMPLEMENTED, f"fake server: {name} not implemented")
        try:
            resp = fn(self, req, ctx)
            log.info("  -> %s", _short(resp))
            return resp
        except DaqFault as f:
            md = [("ni-error", str(f.code))]
            if f.samps_read is not None:
                md.append(("ni-samps-per-chan-read", str(f.samps_read)))
            if f.samps_written is not None:
                md.append(("ni-samps-per-chan-written", str(f.samps_written)))
            log.info("  -> DAQmx error %d %s", f.code, md[1:] or "")
            ctx.set_trailing_metadata(tuple(md))
            ctx.abort(grpc.StatusCode.UNKNOWN, str(f))

    handler.__name__ = name
    return handler


for _name in [n for n in dir(pb_grpc.NiDAQmxServicer) if n[0].isupper()]:
    _impl = FakeNiDAQmx.__dict__.get(_name)
    if callable(_impl):
        setattr(FakeNiDAQmx, _name, _wrap(_name, _impl, True))
    else:
        setattr(FakeNiDAQmx, _name, _wrap(_name, getattr(pb_grpc.NiDAQmxServicer, _name), False))


def serve(port: int, max_workers: int = 8) -> grpc.Server:
    server = grpc.server(futures.ThreadPoolExecutor(max_workers=max_workers))
    pb_grpc.add_NiDAQmxServicer_to_server(FakeNiDAQmx(), server)
    bound = server.add_insecure_port(f"127.0.0.1:{port}")
    server.start()
    log.info("fake NI-DAQmx gRPC server listening on 127.0.0.1:%d", bound)
    return server, bound


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--port", type=int, default=50051)
    ap.add_argument("--log", default=None)
    ap.add_argument("--latency-samples", type=int, default=0)
    args = ap.parse_args()
    global LATENCY_SAMPLES
    LATENCY_SAMPLES = args.latency_samples
    kw = {"filename": args.log, "filemode": "w"} if args.log else {"stream": sys.stderr}
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", **kw)
    server, bound = serve(args.port)
    print(f"fake-daq: listening on 127.0.0.1:{bound}", flush=True)
    try:
        server.wait_for_termination()
    except KeyboardInterrupt:
        server.stop(0)


if __name__ == "__main__":
    main()
