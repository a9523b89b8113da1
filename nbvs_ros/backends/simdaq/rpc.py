"""How every RPC of the simulated board is served: the call's gRPC context, DAQmx errors
as gRPC statuses with NI's trailing metadata, and ``UNIMPLEMENTED`` for the rest.

:func:`handler` wraps an implemented RPC of :class:`.servicer.SimDaqServicer`;
:func:`unimplemented` answers one the simulated device does not have.  :func:`call_active`
lets a blocking read or wait notice that its client has gone.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable

import grpc

from .errors import DaqmxError
from .tasks import CallAbandoned

log = logging.getLogger("nbvs.sim_daq")

_CALL = threading.local()  # the grpc context of the RPC this server thread is serving


def call_active() -> bool:
    """False once the client of this thread's RPC has gone (cancelled, disconnected)."""
    ctx = getattr(_CALL, "ctx", None)
    return ctx is None or ctx.is_active()


def handler(name: str, fn: Callable) -> Callable:
    def rpc(self, req, ctx):
        log.debug("%s", name)
        _CALL.ctx = ctx
        try:
            return fn(self, req, ctx)
        except CallAbandoned as e:
            log.info("%s -> abandoned (%s)", name, e)
            ctx.abort(grpc.StatusCode.UNAVAILABLE, f"sim-daq: {name} abandoned: {e}")
        except DaqmxError as e:
            log.info("%s -> DAQmx error %d", name, e.code)
            ctx.set_trailing_metadata(e.trailing_metadata())
            ctx.abort(grpc.StatusCode.UNKNOWN, str(e))
        except Exception as e:  # a device bug must not kill the server: report it
            log.exception("%s failed", name)
            ctx.abort(grpc.StatusCode.INTERNAL, f"sim-daq: {name} failed: {type(e).__name__}: {e}")
        finally:
            _CALL.ctx = None

    rpc.__name__ = name
    return rpc


def unimplemented(name: str) -> Callable:
    def rpc(self, req, ctx):
        log.info("%s -> UNIMPLEMENTED", name)
        ctx.abort(
            grpc.StatusCode.UNIMPLEMENTED,
            f"sim-daq: the RPC {name} is not implemented by the simulated NI-DAQmx device",
        )

    rpc.__name__ = name
    return rpc
