"""Start the simulated device as a grpcio server on 127.0.0.1."""

from __future__ import annotations

from concurrent import futures
from dataclasses import dataclass, field

from .chain import Wiring
from .device import Device
from .faults import FaultPlan


@dataclass(frozen=True)
class ServerOptions:
    """What ``nbvs sim-daq`` configures: port (0 = any free one), timing mode, wiring, faults."""

    port: int = 0
    realtime: bool = False
    wiring: Wiring = field(default_factory=Wiring)
    faults: FaultPlan = field(default_factory=FaultPlan)
    stall_underflow_s: float = 1.0
    max_workers: int = 16


def serve(options: ServerOptions):
    """Start the server; returns (grpc.Server, bound port, Device).  The plant is compiled first."""
    import grpc  # noqa: PLC0415 - grpcio, from the optional 'daq' extra

    # optional 'daq' extra; importing simdaq must not load nidaqmx
    from nidaqmx._stubs import nidaqmx_pb2_grpc as pb_grpc  # noqa: PLC0415

    # the servicer loads grpc and nidaqmx._stubs
    from .servicer import SimDaqServicer  # noqa: PLC0415

    device = Device(
        options.wiring,
        realtime=options.realtime,
        faults=options.faults,
        stall_underflow_s=options.stall_underflow_s,
    )
    device.chain.warm_up()
    server = grpc.server(
        futures.ThreadPoolExecutor(max_workers=options.max_workers),
        options=[
            ("grpc.max_receive_message_length", 64 << 20),
            ("grpc.max_send_message_length", 64 << 20),
            # gRPC's default SO_REUSEPORT let a second server bind the same port silently
            # (two "Dev1" boards sharing connections): a taken port is refused instead.
            ("grpc.so_reuseport", 0),
        ],
        # Calls beyond the workers get RESOURCE_EXHAUSTED instead of queueing unseen.
        maximum_concurrent_rpcs=options.max_workers,
    )
    pb_grpc.add_NiDAQmxServicer_to_server(SimDaqServicer(device), server)
    try:
        port = server.add_insecure_port(f"127.0.0.1:{options.port}")
    except RuntimeError:  # grpcio raises when the bind fails (port taken, SO_REUSEPORT off)
        port = 0
    if port == 0:
        raise OSError(
            f"cannot listen on 127.0.0.1:{options.port} (in use?); pick another --port or 0"
        )
    server.start()
    return server, port, device
