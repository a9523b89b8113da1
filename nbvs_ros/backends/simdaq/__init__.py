"""A simulated NI-DAQmx board behind NI's gRPC API: ``nbvs sim-daq`` (ROS-free).

The server speaks ``nidaqmx_grpc.NiDAQmx`` (the NI gRPC Device Server's service, stubs from
the nidaqmx wheel), so the real ``nidaqmx`` library - this project's transport or any plain
script - drives it with ``nidaqmx.Task(name, grpc_options=GrpcSessionOptions(channel, name))``.

Board "Dev1" (PCIe-6363-like): ai0..ai15 (+-0.1..+-10 V ranges), ao0..ao3 (+-5/+-10 V).
Wiring (:mod:`.chain`): ao0 -> amplifier (gain V/V) -> piezo -> the core plant -> photodiode
on ai0; ai1 = ao0 looped back; ao1 = stage x (m/V) choosing the soft sample or the hard
reference; both inputs see the outputs ``latency_samples`` ticks late.  Tasks, channels,
timing and buffers: :mod:`.tasks`; the board's operations (write, read, status):
:mod:`.device`; sample clocks, start/stop and time passing: :mod:`.clock`.  RPCs:
:mod:`.servicer` (``IMPLEMENTED``; every other RPC answers UNIMPLEMENTED naming itself).
Errors: :mod:`.errors`.  Faults: :mod:`.faults`.

Deviations from a real NI board and driver (known, deliberate):

* no ADC/DAC quantisation, no input noise except the plant's photodiode noise; an input
  saturates at the board range chosen for its min/max (real boards read slightly beyond);
* only AO can be the clock master: AI may use ``/Dev1/ao/SampleClock`` and/or
  ``/Dev1/ao/StartTrigger``; AO on another clock source, or any other trigger/route,
  raises -89120 at start.  An AI started by the AO start trigger on its own clock is
  modelled as ticking with the AO sample clock (use the same rate);
* an AI binds to one AO generation: restarting the AO alone does not clock an AI that is
  still running from the previous generation (restart both, as usual);
* stopping an AO task discards its buffer (write again before the next start);
  with regeneration allowed the samples written so far repeat cyclically;
* a write that does not fit into the free buffer space waits (up to its timeout) and then
  writes nothing (-200292), where DAQmx writes what fits;
* without ``--realtime`` the clock runs as fast as the application allows (see
  :mod:`.clock`); a starved non-regenerating generation underflows after
  ``stall_underflow_s`` of wall time instead of at once;
* on a read timeout the partial samples are consumed but not delivered (as the NI gRPC
  Device Server does: the error status carries only their count);
* the plant only evolves while the AO sample clock ticks; a new sample rate builds a new
  plant at rest (it is discretised at the sample rate).
"""

from __future__ import annotations

from .chain import Wiring
from .device import Device
from .errors import CODES, DaqmxError
from .faults import KINDS as FAULT_KINDS
from .faults import FaultPlan, FaultSpecError, parse_fault
from .server import ServerOptions, serve
from .tasks import BoardSpec

__all__ = [
    "CODES",
    "FAULT_KINDS",
    "BoardSpec",
    "DaqmxError",
    "Device",
    "FaultPlan",
    "FaultSpecError",
    "ServerOptions",
    "Wiring",
    "parse_fault",
    "serve",
]
